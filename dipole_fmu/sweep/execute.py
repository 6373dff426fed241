"""The client of a sweep: sends batches of points to Dask workers, writes their rows as they come,
resumes, and ends with one table, a summary and the figures.

Files in the output folder:

* ``sweep.json``: what the sweep is (the scenario's hash, the grid or sample, the FMUs' hashes,
  the backend). A sweep into a folder that holds another sweep is refused, naming what changed.
* ``points/part-<first>-<last>.parquet``: the rows of one finished batch (or of one point), written
  by the client beside and renamed into place; a batch that Dask runs twice (retries, lost workers)
  replaces its own file, so no point is lost or written twice. Re-running skips the points found
  there.
* ``points.parquet`` (and ``points.csv`` with ``csv=True``): every row, by point id, at the end.
* ``summary.json``: counts, the fraction converged, the worst points, the backend, wall time.

A batch whose task fails (its worker died ``retries`` times: a point that crashes its process, or
workers lost) is sent again as single points; a single point that still fails is recorded as
``"worker lost"`` with Dask's message, and the rest of its batch keeps its results. A task Dask
cancels on its own (no verdict on its points) is sent again, up to :data:`MAX_CANCELLED` times.
Batches run in the order of their points.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from ..runner import output_lock
from ..errors import ResultWriteError
from ..files import replaced_atomically, write_json
from ..signals import on_signals
from .points import SweepError, parse_axis
from .run import OUTCOME_COLUMNS, SweepSpec, run_batch

#: points a batch holds at most (a converging fig3 point takes ~10 ms on native FMUs: a batch of
#: 64 is ~0.5 s against Dask's ~1 ms a task)
DEFAULT_BATCH = 64


def scenario_axes(scenario, texts):
    """``--grid`` texts as axes over ``scenario``'s parameters and start values: each name must be
    a component's parameter, or an input no connection drives (one line naming it, else)."""
    from ..errors import ScenarioError
    from ..scenario.checks import check_not_driven, check_settable

    def unit_of(name):
        comp, _, var = name.partition(".")
        if comp not in scenario.descriptions:
            raise SweepError(f"--grid {name}: unknown component {comp!r}; the scenario has "
                             f"{', '.join(scenario.descriptions)}")
        md_vars = {v.name: v for v in scenario.descriptions[comp].modelVariables}
        try:
            check_settable(f"--grid {name}", var, md_vars)
            check_not_driven(f"--grid {name}", comp, var, scenario.connections)
        except ScenarioError as exc:
            raise SweepError(str(exc)) from None
        if md_vars[var].type not in ("Real", "Float64"):
            raise SweepError(f"--grid {name}: {md_vars[var].type} variables are not swept (Real and Float64 only)")
        return md_vars[var].unit
    return [parse_axis(text, unit_of) for text in texts]


def _digest(text):
    return hashlib.sha256(text.encode()).hexdigest()


def sweep_identity(scenario, axes, samples, seed, spec, subset=None):
    """What makes two sweeps the same: compared when a folder is reused (``subset``: the ids, in the
    sweep they come from, of the points of a sweep over some of its points)."""
    source = Path(scenario.path)  # a TOML or an SSP archive: its bytes
    scenario_digest = hashlib.sha256(source.read_bytes()).hexdigest() if source.is_file() else _digest(str(source))
    return {"scenario": {"name": scenario.name, "file_sha256": scenario_digest, "master": scenario.master,
                         "step": scenario.step, "stop_time": scenario.stop_time,
                         "parameters": {c.name: {k: v for k, v in sorted(c.start_values.items())}
                                        for c in scenario.components}},
            "grid": {"axes": [a.spec() for a in axes], "samples": samples, "seed": seed if samples else None,
                     **({"subset_sha256": _digest(json.dumps(list(subset)))} if subset is not None else {})},
            "fmus": dict(sorted(spec.digests.items())), "backend": scenario.backend,
            "point_timeout_s": spec.timeout if math.isfinite(spec.timeout) else None}


def check_identity(path, identity):
    """Write ``sweep.json`` for a new sweep (or for a resumed one whose point time limit changed),
    or refuse a folder holding a different one; returns the record found (None for a new sweep)."""
    old = None
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise SweepError(f"{path}: not a sweep record ({' '.join(str(exc).split())}); choose another --out") \
                from None
        if not isinstance(old, dict):
            raise SweepError(f"{path}: not a sweep record (it holds a JSON {type(old).__name__}, not an object); "
                             "choose another --out")
        changed = [key for key in ("scenario", "grid", "fmus", "backend") if old.get(key) != identity[key]]
        if changed:
            raise SweepError(f"{path}: this folder holds another sweep (its {', '.join(changed)} changed); "
                             "choose another --out or remove the folder")
        if old.get("point_timeout_s") == identity["point_timeout_s"]:
            return old
    path.parent.mkdir(parents=True, exist_ok=True)
    with replaced_atomically(path, "w", encoding="utf-8") as f:
        json.dump(identity, f, indent=2)
    return old


def _schema(axes):
    import pyarrow as pa
    types = {"status": pa.string(), "converged": pa.bool_(), "branch_switches": pa.int64(), "steps": pa.int64(),
             "message": pa.string()}
    fields = [pa.field("id", pa.int64())] + [pa.field(a.name, pa.float64()) for a in axes]
    return pa.schema(fields + [pa.field(c, types.get(c, pa.float64())) for c in OUTCOME_COLUMNS])


def write_part(folder, axes, points, rows):
    """The rows of finished points (``(id, row)``) as one Parquet file, named by their ids."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    records = [{"id": pid, **points[pid], **row} for pid, row in rows]
    table = pa.Table.from_pylist(records, schema=_schema(axes))
    ids = [pid for pid, _ in rows]
    _write(folder / f"part-{min(ids):08d}-{max(ids):08d}.parquet", lambda f: pq.write_table(table, f))


def _write(path, write):
    """``write(file)`` into ``path`` atomically; a failure (a full disk) names the file."""
    try:
        with replaced_atomically(path) as f:
            write(f)
    except OSError as exc:
        raise ResultWriteError(f"{path}: cannot write: {exc.strerror or exc}") from None


def read_parts(folder, total=None):
    """Every row written so far, one per point id (the file written last wins): a pyarrow Table by
    point id, or None.

    With ``total`` (the sweep's number of points) a part that is not the sweep's (unreadable,
    another schema, ids missing or outside 0 .. total - 1) raises SweepError naming the file."""
    import pyarrow as pa
    import pyarrow.compute  # noqa: F401 (pa.compute)
    import pyarrow.parquet as pq
    folder = Path(folder)
    files = sorted(folder.glob("part-*.parquet"), key=lambda f: (f.stat().st_mtime_ns, f.name)) \
        if folder.is_dir() else []
    if not files:
        return None
    tables = []
    for f in files:
        try:
            if not f.is_file():
                raise ValueError("not a file")
            table = pq.read_table(f)
        except (OSError, ValueError, pa.ArrowException) as exc:
            raise SweepError(f"{f}: not a part of this sweep ({' '.join(str(exc).split())[:200]}); remove it to "
                             "compute its points again") from None
        if tables and table.schema != tables[0].schema:
            raise SweepError(f"{f}: not a part of this sweep (its columns differ from {files[0].name}'s); remove it "
                             "to compute its points again")
        ids = table.column("id") if "id" in table.column_names else None
        if ids is None or not pa.types.is_integer(ids.type) or ids.null_count:
            raise SweepError(f"{f}: not a part of this sweep (no whole-number point id in every row); remove it to "
                             "compute its points again")
        if total is not None and len(ids) and not (0 <= pa.compute.min(ids).as_py() and
                                                   pa.compute.max(ids).as_py() < total):
            raise SweepError(f"{f}: holds point ids outside this sweep's 0 .. {total - 1}; remove it to compute its "
                             "points again")
        tables.append(table)
    table = pa.concat_tables(tables)
    ids = table.column("id").to_pylist()
    last = {pid: i for i, pid in enumerate(ids)}
    return table.take(pa.array(sorted(last.values(), key=lambda i: ids[i])))  # by point id


def _stopping(flag):
    """SIGINT and SIGTERM set ``flag["signal"]``: the client stops sending, keeps what is written."""
    return on_signals(lambda name: flag.__setitem__("signal", name))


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
    with dask.config.set({"distributed.scheduler.allowed-failures": retries, "distributed.worker.daemon": False,
                          "distributed.scheduler.worker-saturation": 1.0}):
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


#: times a batch is sent again after Dask cancelled it (not an error of its points: it gets no
#: verdict from that, so it does not count against ``retries``)
MAX_CANCELLED = 5


def _spec(spec):
    return spec


def _cancellation(future):
    """The error a future that did not finish and holds no exception gives (Dask's cancellation,
    with its reason)."""
    try:
        future.result(timeout=5)
    except Exception as exc:  # noqa: BLE001 (the error is the message)
        return exc
    return RuntimeError(f"Dask ended the task as {future.status!r}")


def run_sweep(scenario, axes, points, out_dir, workers=None, scheduler=None, batch_size=None, retries=2,
              timeout=60.0, samples=None, seed=0, csv=False, progress=None, after=None, subset=None):
    """Run a sweep (see the module) and return its summary dict.

    Parameters
    ----------
    scenario : Scenario
    axes : list of Axis
    points : list of dict
        ``{name: value}`` by point id (the list index).
    out_dir : path-like
    workers, scheduler :
        A LocalCluster of ``workers`` processes, or an existing scheduler's address or file.
    batch_size : int or None
        Points a task; default :data:`DEFAULT_BATCH`, fewer so that every worker gets 4 tasks.
    retries : int
        Times a task is sent again after its worker died.
    timeout : float
        A point's wall-time limit (s).
    subset : list of int or None
        For a sweep over some points of another (``points`` are those): their ids there, part of
        the sweep's identity.
    """
    from distributed import KilledWorker, as_completed
    out_dir = Path(out_dir)
    scenario = scenario.resolved()  # its built-in FMUs made where missing or stale
    spec = SweepSpec.of(scenario, timeout)
    identity = sweep_identity(scenario, axes, samples, seed, spec, subset)
    out_dir.mkdir(parents=True, exist_ok=True)
    stop = {}
    bar = None
    started = time.perf_counter()
    with output_lock(out_dir), _stopping(stop):
        old = check_identity(out_dir / "sweep.json", identity)
        parts = out_dir / "points"
        parts.mkdir(parents=True, exist_ok=True)
        done_table = read_parts(parts, len(points))
        done = set(done_table.column("id").to_pylist()) if done_table is not None else set()
        if old is not None and old.get("point_timeout_s", identity["point_timeout_s"]) != identity["point_timeout_s"]:
            # another time limit: the points that ran out of time are computed again under it
            statuses = done_table.column("status").to_pylist()
            done -= {pid for pid, status in zip(done_table.column("id").to_pylist(), statuses) if status == "timeout"}
        pending = [pid for pid in range(len(points)) if pid not in done]
        n_workers, size = max(1, workers or os.cpu_count() or 1), batch_size or DEFAULT_BATCH
        with dask_client(workers, scheduler, retries, stop) as client:
            n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            size = batch_size or max(1, min(DEFAULT_BATCH, math.ceil(len(pending) / (4 * n_workers))))
            batches = [pending[i:i + size] for i in range(0, len(pending), size)]
            show = progress if progress is not None else sys.stderr.isatty()
            if show:
                from tqdm import tqdm
                bar = tqdm(total=len(points), initial=len(done), unit="point", file=sys.stderr, mininterval=0.5)
            token = _digest(json.dumps(identity, sort_keys=True))[:12]
            # the spec as a task, not scattered data: a worker that dies with it does not lose it (the
            # scheduler computes it again); the workers get it once from each other
            specs = [client.submit(_spec, spec, pure=False, key=f"dipole-sweep-spec-{token}-0")]
            sent, attempts, cancelled = {}, {}, {}

            def submit(batch):
                attempt = attempts[tuple(batch)] = attempts.get(tuple(batch), -1) + 1
                if specs[-1].status in ("cancelled", "lost"):  # Dask lost the spec itself: sent again
                    specs.append(client.submit(_spec, spec, pure=False, key=f"dipole-sweep-spec-{token}-{len(specs)}"))
                # in the order of the points (tasks sent together would otherwise tie, in no set order)
                future = client.submit(run_batch, specs[-1], [(pid, points[pid]) for pid in batch],
                                       retries=retries, pure=False, priority=-batch[0],
                                       key=f"dipole-sweep-{token}-{batch[0]}-{batch[-1]}-{len(batch)}-{attempt}")
                sent[future.key] = future, batch
                return future

            def finished(future):
                """Write what a finished (or failed) batch gave; False if it was sent again."""
                _, batch = sent.pop(future.key)
                if future.status == "finished":
                    rows = future.result()
                elif future.status == "cancelled" and cancelled.get(tuple(batch), 0) < MAX_CANCELLED:
                    # Dask dropped the task (a lost dependency, say): no verdict on its points; sent again
                    cancelled[tuple(batch)] = cancelled.get(tuple(batch), 0) + 1
                    queue.add(submit(batch))
                    return False
                elif len(batch) > 1:  # the batch failed: its points one by one, so that only the bad one fails
                    for pid in batch:
                        queue.add(submit([pid]))
                    return False
                else:
                    exc = future.exception() if future.status == "error" else _cancellation(future)
                    status = "worker lost" if isinstance(exc, KilledWorker) else "failed"
                    rows = [(batch[0], dict(dict.fromkeys(OUTCOME_COLUMNS), status=status, converged=False,
                                            message=" ".join(f"{type(exc).__name__}: {exc}".split())))]
                write_part(parts, axes, points, rows)
                if bar is not None:
                    bar.update(len(rows))
                return True

            failed_futures = []
            queue = as_completed([submit(b) for b in batches])
            # the client waits in short sleeps, not in Dask's blocking iteration: a signal is seen at once
            while not stop and not queue.is_empty():
                if not queue.has_ready():
                    time.sleep(0.02)
                    continue
                for future in queue.next_batch(block=False):
                    if future.status != "finished":
                        # held to the end: releasing a failed task while its points run again made Dask
                        # cancel them now and then ("cancelled", no exception)
                        failed_futures.append(future)
                    finished(future)
            if stop:
                # every point whose result reached the client is written; the rest is computed on resume
                for future, batch in list(sent.values()):
                    if future.status == "finished":
                        finished(future)
                client.cancel([f for f, _ in sent.values()])
        if bar is not None:
            bar.close()
        table = read_parts(parts, len(points))
        summary = summarize_sweep(table, len(points), scenario, time.perf_counter() - started, n_workers, size)
        summary["resumed"] = len(done)
        summary["interrupted_by"] = stop.get("signal")
        if table is not None:
            import pyarrow.csv as pacsv
            import pyarrow.parquet as pq
            _write(out_dir / "points.parquet", lambda f: pq.write_table(table, f))
            if csv:
                _write(out_dir / "points.csv", lambda f: pacsv.write_csv(table, f))
        write_json(out_dir / "summary.json", summary)
        if after is not None and table is not None and not stop:
            after(table, summary)
    return summary


def summarize_sweep(table, total, scenario, wall, workers, batch_size, worst=10):
    """Counts, the fraction converged and the worst points of the rows written."""
    rows = table.to_pylist() if table is not None else []
    converged = [r for r in rows if r["converged"]]
    statuses = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    slowest = sorted(converged, key=lambda r: -r["time_to_goal"])[:worst]
    not_converged = [r for r in rows if not r["converged"]][:worst]
    return {"scenario": scenario.name, "backend": scenario.backend, "points": total, "done": len(rows),
            "statuses": statuses, "fraction_converged": len(converged) / len(rows) if rows else None,
            "worst_not_converged": not_converged, "slowest_converged": slowest, "wall_time_s": wall,
            "workers": workers, "batch_size": batch_size}
