"""The Dask cluster of a sweep: a local one of worker processes, or a running scheduler by its
address; its workers ended (and their semaphores released) when the sweep ends or is stopped."""
from __future__ import annotations

import asyncio
import json
import os
from contextlib import ExitStack, contextmanager
from pathlib import Path

from .points import SweepError


#: how long a local worker whose process died is waited for before its nanny is closed (Dask's: 15 s);
#: its nanny restarts it, and a nanny that gave up is started again by :meth:`SweepWorkers.revive`
LOCAL_WORKER_KEPT_S = 86400
#: the protocols of a Dask scheduler address a sweep connects to (inproc is one process's own)
SCHEDULER_PROTOCOLS = ("tcp", "tls", "ws", "wss", "ucx")


def scheduler_target(scheduler):
    """The keyword arguments of ``distributed.Client`` for ``--scheduler``: an address
    (``tcp://host:port``) or a scheduler file (JSON with an ``address``); SweepError otherwise."""
    from distributed.comm.addressing import parse_address, parse_host_port
    text = str(scheduler)
    where = f"--scheduler {text!r}"
    path = Path(text)
    if not text.strip():
        raise SweepError("--scheduler: empty; give a scheduler's address (tcp://host:port) or its scheduler file")
    if "://" in text:
        protocol, _, location = text.partition("://")
        if protocol not in SCHEDULER_PROTOCOLS:
            raise SweepError(f"{where}: the protocol {protocol!r} is not one a sweep connects to "
                             f"({', '.join(SCHEDULER_PROTOCOLS)})")
        try:
            parse_address(text)
            parse_host_port(location)
        except (ValueError, TypeError) as exc:
            raise SweepError(f"{where}: not an address (tcp://host:port): {exc}") from None
        return {"address": text}
    if path.is_dir():
        raise SweepError(f"{where}: is a directory, not a scheduler file")
    if not path.is_file():
        raise SweepError(f"{where}: no such scheduler file, and not an address (tcp://host:port)")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise SweepError(f"{where}: not a scheduler file (JSON with an address): {exc}") from None
    address = info.get("address") if isinstance(info, dict) else None
    if not isinstance(address, str) or "://" not in address:
        raise SweepError(f"{where}: not a scheduler file (it has no \"address\": \"tcp://host:port\")")
    return scheduler_target(address)


def _end_local_workers(cluster):
    """End a LocalCluster's worker processes at once (a point may run for minutes in C, and its
    batch is computed again on resume): SIGKILL, then wait for them (1 s at most)."""
    import psutil
    processes = []
    for nanny in list(cluster.workers.values()):
        nanny.close_gracefully(reason="the sweep was stopped")  # (not restarted: its close then waits for none)
        pid = getattr(getattr(getattr(nanny, "process", None), "process", None), "pid", None)
        try:
            if pid:
                process = psutil.Process(pid)
                processes += [process, *process.children(recursive=True)]
        except psutil.Error:
            pass
    for process in processes:
        try:
            process.kill()
        except psutil.Error:
            pass
    psutil.wait_procs(processes, timeout=1.0)


@contextmanager
def dask_client(workers=None, scheduler=None, retries=2, stop=None):
    """A Dask client: on an existing scheduler (``ADDRESS`` or a scheduler file), else on a
    LocalCluster of ``workers`` single-threaded worker processes. When ``stop`` (a dict) is set on
    leaving, the local workers are ended at once instead of finishing their tasks."""
    import dask
    import logging
    from distributed import Client, LocalCluster
    # Dask logs a dying worker with tracebacks (the nanny's and the comms'); the sweep records the
    # points it cost ("worker lost") and says how many: its own logging stays quiet
    for name in list(logging.root.manager.loggerDict):
        if name.split(".")[0] in ("distributed", "asyncio", "tornado"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
    if scheduler is not None:
        target = scheduler_target(scheduler)
        try:
            client = Client(timeout="20s", **target)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect: {' '.join(str(exc).split())}") from None
        try:
            yield client
        finally:
            client.close(timeout=2 if stop else None)
        return
    # a worker holds only the task it runs (saturation 1): when a point takes its process down, no
    # other task on that worker is counted as involved in the death
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "critical")  # the worker processes' logging too
    # workers ended on a signal leave their semaphores to multiprocessing's resource tracker, which
    # cleans them up at exit and warns: the tracker process, started with the workers, is quiet
    warnings_before = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = ",".join(filter(None, [warnings_before,
                                                           "ignore::UserWarning:multiprocessing.resource_tracker"]))
    # the nanny restarts a worker whose process died; Dask's cluster would close a nanny whose worker
    # is not back 15 s after a death ("lost-worker-timeout", meant for batch jobs), and with it the
    # last worker of a sweep whose points crash it again and again: the sweep then waited for ever
    with dask.config.set({"distributed.scheduler.allowed-failures": retries, "distributed.worker.daemon": False,
                          "distributed.scheduler.worker-saturation": 1.0,
                          "distributed.deploy.lost-worker-timeout": f"{LOCAL_WORKER_KEPT_S}s"}):
        # (the scheduler's HTTP server on a free port: Dask's 8787 may be taken, and it warns then)
        try:
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                                   dashboard_address=":0")
        finally:
            if warnings_before is None:
                os.environ.pop("PYTHONWARNINGS", None)
            else:
                os.environ["PYTHONWARNINGS"] = warnings_before
        client = Client(cluster)
        try:
            yield client
        finally:
            if stop:
                _end_local_workers(cluster)
            try:
                client.close(timeout=1 if stop else None)
                cluster.close(timeout=1 if stop else None)
            except Exception:  # noqa: BLE001 (its workers are ended: what is left is Dask's own cleanup)
                if not stop:
                    raise
            finally:
                # the FMUs extracted by workers that ended without their exit handlers: ended here,
                # or crashed by a point with no worker after them to remove them
                from ..sim.loaded import remove_orphaned_extractions
                remove_orphaned_extractions()


async def _restart(cluster, names):
    """Start the local cluster's workers ``names`` anew (on its event loop)."""
    from distributed.core import Status
    for name in names:
        nanny = cluster.workers.pop(name, None)
        if nanny is not None and nanny.status == Status.failed:
            try:
                await nanny.close(timeout=5)
            except Exception:  # noqa: BLE001 (what failed is replaced)
                pass
    try:
        await cluster._correct_state()  # (SpecCluster: the workers of its spec that it lacks)
    except Exception:  # noqa: BLE001 (a worker that died while starting again: the next look restarts it)
        pass


class SweepWorkers:
    """The Dask client one or more sweeps run on (``sweep --versus`` runs its rules' sweeps, and their
    extended passes, on one cluster): :func:`dask_client`, entered when a sweep first asks for it
    (:meth:`client`: a sweep refused before it computes anything starts no cluster) and left by
    :meth:`close` (or leaving the ``with`` block). ``stop``: set by the sweep that a signal stopped,
    so that the local workers are ended at once."""

    def __init__(self, workers=None, scheduler=None, retries=2):
        self.workers, self.scheduler, self.retries = workers, scheduler, retries
        self.stop = {}
        self._stack = ExitStack()
        self._client = None
        self._restarting = None  # (a restart of local workers under way: a concurrent future)

    def client(self):
        if self._client is None:
            self._client = self._stack.enter_context(dask_client(self.workers, self.scheduler, self.retries, self.stop))
        return self._client

    def close(self):
        self._settle()
        self._client = None
        self._stack.close()

    def _settle(self):
        """Wait for a restart of workers under way (its workers are then the cluster's, ended with it)."""
        if self._restarting is not None:
            try:
                self._restarting.result(timeout=30)
            except Exception:  # noqa: BLE001 (see _restart)
                pass
            self._restarting = None

    def revive(self):
        """Start again the local workers whose nanny gave up (Dask's nanny restarts a worker whose
        process died, but not one that died while starting: a point that crashes it at once) or that
        Dask's cluster closed; the number of workers started, 0 where none was missing (and always on
        a scheduler's workers, which are not the sweep's)."""
        from distributed.core import Status
        cluster = getattr(self._client, "cluster", None)
        if cluster is None or (self._restarting is not None and not self._restarting.done()):
            return 0
        missing = [name for name in cluster.worker_spec if name not in cluster.workers
                   or cluster.workers[name].status in (Status.closed, Status.failed)]
        if missing:
            self._restarting = asyncio.run_coroutine_threadsafe(_restart(cluster, missing), cluster.loop.asyncio_loop)
        return len(missing)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._settle()
        return self._stack.__exit__(*exc)
