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
``"worker lost"`` with Dask's message, and the rest of its batch keeps its results.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from ..sim.results import replaced_atomically, write_json
from .points import SweepError, parse_axis
from .run import OUTCOME_COLUMNS, SweepSpec, run_batch

#: points a batch holds at most (a converging fig3 point takes ~10 ms on native FMUs: a batch of
#: 64 is ~0.5 s against Dask's ~1 ms a task)
DEFAULT_BATCH = 64


def scenario_axes(scenario, texts):
    """``--grid`` texts as axes over ``scenario``'s parameters and start values: each name must be
    a component's parameter, or an input no connection drives (one line naming it, else)."""
    from ..scenario.loader import ScenarioError, _check_not_driven, _check_settable

    def unit_of(name):
        comp, _, var = name.partition(".")
        if comp not in scenario.descriptions:
            raise SweepError(f"--grid {name}: unknown component {comp!r}; the scenario has "
                             f"{', '.join(scenario.descriptions)}")
        md_vars = {v.name: v for v in scenario.descriptions[comp].modelVariables}
        try:
            _check_settable(f"--grid {name}", var, md_vars)
            _check_not_driven(f"--grid {name}", comp, var, scenario.connections)
        except ScenarioError as exc:
            raise SweepError(str(exc)) from None
        if md_vars[var].type not in ("Real", "Float64"):
            raise SweepError(f"--grid {name}: {md_vars[var].type} variables are not swept (Real and Float64 only)")
        return md_vars[var].unit
    return [parse_axis(text, unit_of) for text in texts]


def _digest(text):
    return hashlib.sha256(text.encode()).hexdigest()


def sweep_identity(scenario, axes, samples, seed, spec):
    """What makes two sweeps the same: compared when a folder is reused."""
    scenario_text = Path(scenario.path).read_text() if Path(scenario.path).is_file() else str(scenario.path)
    return {"scenario": {"name": scenario.name, "file_sha256": _digest(scenario_text), "master": scenario.master,
                         "step": scenario.step, "stop_time": scenario.stop_time,
                         "parameters": {c.name: {k: v for k, v in sorted(c.start_values.items())}
                                        for c in scenario.components}},
            "grid": {"axes": [a.spec() for a in axes], "samples": samples, "seed": seed if samples else None},
            "fmus": dict(sorted(spec.digests.items())), "backend": scenario.backend}


def check_identity(path, identity):
    """Write ``sweep.json`` for a new sweep, or refuse a folder holding a different one."""
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise SweepError(f"{path}: not a sweep record ({exc}); choose another --out") from None
        changed = [key for key in ("scenario", "grid", "fmus", "backend") if old.get(key) != identity[key]]
        if changed:
            raise SweepError(f"{path}: this folder holds another sweep (its {', '.join(changed)} changed); "
                             "choose another --out or remove the folder")
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with replaced_atomically(path, "w", encoding="utf-8") as f:
        json.dump(identity, f, indent=2)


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
    with replaced_atomically(folder / f"part-{min(ids):08d}-{max(ids):08d}.parquet") as f:
        pq.write_table(table, f)


def read_parts(folder):
    """Every row written so far, one per point id (the last file wins): a pyarrow Table or None."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    files = sorted(Path(folder).glob("part-*.parquet")) if Path(folder).is_dir() else []
    if not files:
        return None
    table = pa.concat_tables([pq.read_table(f) for f in files])
    ids = table.column("id").to_pylist()
    last = {pid: i for i, pid in enumerate(ids)}
    return table.take(pa.array(sorted(last.values(), key=lambda i: ids[i])))  # by point id


@contextmanager
def _stopping(flag):
    """SIGINT and SIGTERM set ``flag["signal"]``: the client stops sending, keeps what is written."""
    def request(signum, frame):
        flag["signal"] = signal.Signals(signum).name
    previous = {}
    try:
        for s in (signal.SIGINT, signal.SIGTERM):
            previous[s] = signal.signal(s, request)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextmanager
def dask_client(workers=None, scheduler=None, retries=2):
    """A Dask client: on an existing scheduler (``ADDRESS`` or a scheduler file), else on a
    LocalCluster of ``workers`` single-threaded worker processes."""
    import dask
    import logging
    from distributed import Client, LocalCluster
    # Dask logs a dying worker with tracebacks (the nanny's and the comms'); the sweep records the
    # points it cost ("worker lost") and says how many: its own logging stays quiet
    for name in list(logging.root.manager.loggerDict):
        if name.split(".")[0] in ("distributed", "asyncio", "tornado"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
    if scheduler is not None:
        kwargs = {"scheduler_file": scheduler} if Path(scheduler).is_file() else {"address": scheduler}
        try:
            client = Client(timeout="20s", **kwargs)
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        try:
            yield client
        finally:
            client.close()
        return
    # a worker holds only the task it runs (saturation 1): when a point takes its process down, no
    # other task on that worker is counted as involved in the death
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "critical")  # the worker processes' logging too
    with dask.config.set({"distributed.scheduler.allowed-failures": retries, "distributed.worker.daemon": False,
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
            cluster.close()


def _spec(spec):
    return spec


def run_sweep(scenario, axes, points, out_dir, workers=None, scheduler=None, batch_size=None, retries=2,
              timeout=60.0, samples=None, seed=0, csv=False, progress=None, after=None):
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
    """
    from distributed import as_completed
    out_dir = Path(out_dir)
    spec = SweepSpec.of(scenario, timeout)
    identity = sweep_identity(scenario, axes, samples, seed, spec)
    check_identity(out_dir / "sweep.json", identity)
    parts = out_dir / "points"
    parts.mkdir(parents=True, exist_ok=True)
    done_table = read_parts(parts)
    done = set(done_table.column("id").to_pylist()) if done_table is not None else set()
    pending = [pid for pid in range(len(points)) if pid not in done]
    started = time.perf_counter()
    stop = {}
    bar = None
    with dask_client(workers, scheduler, retries) as client, _stopping(stop):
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
        spec_future = client.submit(_spec, spec, pure=False, key=f"dipole-sweep-spec-{token}")

        def submit(batch):
            attempt = tries.get(tuple(batch), 0)
            future = client.submit(run_batch, spec_future, [(pid, points[pid]) for pid in batch], retries=retries,
                                   pure=False, key=f"dipole-sweep-{token}-{batch[0]}-{batch[-1]}-{len(batch)}-{attempt}")
            sent[future.key] = future, batch
            return future
        from distributed import KilledWorker
        sent, tries = {}, {}
        queue = as_completed([submit(b) for b in batches])
        for future in queue:
            if stop:
                break
            _, batch = sent.pop(future.key)
            if future.status == "finished":
                rows = future.result()
            elif future.status == "cancelled" and tries.get(tuple(batch), 0) < retries:
                tries[tuple(batch)] = tries.get(tuple(batch), 0) + 1  # Dask gave up on it: send it again
                queue.add(submit(batch))
                continue
            elif len(batch) > 1:  # the batch failed: its points one by one, so that only the bad one fails
                for pid in batch:
                    queue.add(submit([pid]))
                continue
            else:
                exc = future.exception()
                status = "worker lost" if isinstance(exc, KilledWorker) else "failed"
                rows = [(batch[0], dict(dict.fromkeys(OUTCOME_COLUMNS), status=status, converged=False,
                                        message=" ".join(f"{type(exc).__name__}: {exc}".split())))]
            write_part(parts, axes, points, rows)
            if bar is not None:
                bar.update(len(rows))
        if stop:
            client.cancel([f for f, _ in sent.values()])  # the batches not finished
    if bar is not None:
        bar.close()
    table = read_parts(parts)
    summary = summarize_sweep(table, len(points), scenario, time.perf_counter() - started, n_workers, size)
    summary["interrupted_by"] = stop.get("signal")
    if table is not None:
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
        with replaced_atomically(out_dir / "points.parquet") as f:
            pq.write_table(table, f)
        if csv:
            with replaced_atomically(out_dir / "points.csv") as f:
                pacsv.write_csv(table, f)
    write_json(out_dir / "summary.json", summary)
    if after is not None and table is not None:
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
