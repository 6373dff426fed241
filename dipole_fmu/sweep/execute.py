"""The client of a sweep: sends batches of points to Dask workers, writes their rows as they come,
resumes, and ends with one table, a summary and the figures.

Files in the output folder:

* ``sweep.json``: what the sweep is (the scenario's hash, the grid or sample, the FMUs' hashes,
  the backend). A sweep into a folder that holds another sweep is refused, naming what changed.
* ``points/part-<first>-<last>.parquet``: the rows of the batches (or single points) that ended
  within :data:`PART_S`, written by the client beside and renamed into place; each task's rows are
  written once, whatever Dask ran twice (retries, lost workers), so no point is lost or written
  twice. Re-running skips the points found there. A sweep's end replaces more than
  :data:`CONSOLIDATE_PARTS` parts by one.
* ``points.parquet`` (and ``points.csv`` with ``csv=True``): every row, by point id, at the end.
* ``summary.json``: counts, the fraction converged, the worst points, the backend, wall time, and
  the throughput of the points this run computed (points/s, steps/s, the share of their time in
  the step loop: :func:`throughput`).

A batch whose task fails (its worker died ``retries`` times: a point that crashes its process, or
workers lost) is sent again as single points; a single point that still fails is recorded as
``"worker lost"`` with Dask's message, and the rest of its batch keeps its results. A task Dask
cancels on its own (no verdict on its points), or one that failed because the workers holding the
sweep's spec died (points crashing them), is sent again, up to :data:`MAX_CANCELLED` times.
Batches run in the order of their points, :data:`IN_FLIGHT` tasks a worker sent at a time. The
local workers are looked at every :data:`WORKERS_LOOK_S`: a worker Dask no longer restarts (one
that died while starting) is started again (:meth:`~.cluster.SweepWorkers.revive`); if no task
ends however often they are started, the points still to do are recorded as ``"worker lost"``.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from ..runner import output_lock
from ..files import write_json
from ..signals import on_signals
from .cluster import SweepWorkers
from .folder import (check_identity, consolidate_parts, digest, latest_rows, part_files, read_parts, sweep_identity,
                     write_atomically, write_part)
from .points import SweepError, parse_axis
from .rows import LOOP_TIME, OUTCOME_COLUMNS
from .run import SweepSpec, run_batch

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


def _stopping(flag):
    """SIGINT and SIGTERM set ``flag["signal"]``: the client stops sending, keeps what is written."""
    return on_signals(lambda name: flag.__setitem__("signal", name))


#: times a batch is sent again after Dask cancelled it (not an error of its points: it gets no
#: verdict from that, so it does not count against ``retries``)
MAX_CANCELLED = 5


#: tasks a worker sent at a time
IN_FLIGHT = 3
#: seconds of rows a part of the output folder holds at most
PART_S = 1.0
#: parts in the output folder beyond which a sweep's end replaces them by one
CONSOLIDATE_PARTS = 64
#: seconds between two looks at the local workers (:meth:`~.cluster.SweepWorkers.revive`)
WORKERS_LOOK_S = 1.0
#: local workers started again in a row, beyond those the tasks under way may cost (each its
#: ``retries + 1`` deaths), after which a sweep records its points still to do as "worker lost"
MAX_RESTARTS = 5


def lost_rows(batch, message, status="worker lost"):
    """The rows of points that got no result (``status``: "worker lost", or "failed"), with
    ``message``."""
    return [(pid, dict(dict.fromkeys(OUTCOME_COLUMNS), status=status, converged=False,
                       message=" ".join(str(message).split()))) for pid in batch]


def _spec(spec):
    return spec


def _spec_lost(future):
    """Whether a failed task failed for its spec's sake: the spec task was on the workers that died
    (Dask's KilledWorker names the spec), not on its own points."""
    from distributed import KilledWorker
    if future.status != "error":
        return False
    exc = future.exception()
    return isinstance(exc, KilledWorker) and str(getattr(exc, "task", "")).startswith("dipole-sweep-spec-")


def _cancellation(future):
    """The error a future that did not finish and holds no exception gives (Dask's cancellation,
    with its reason)."""
    try:
        future.result(timeout=5)
    except Exception as exc:  # noqa: BLE001 (the error is the message)
        return exc
    return RuntimeError(f"Dask ended the task as {future.status!r}")


def run_sweep(scenario, axes, points, out_dir, workers=None, scheduler=None, batch_size=None, retries=2,
              timeout=60.0, samples=None, seed=0, csv=False, progress=None, after=None, subset=None, on=None):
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
    retries : int
        Times a task is sent again after its worker died.
    on : SweepWorkers or None
        The cluster to run on, shared with other sweeps (``workers``, ``scheduler`` and ``retries``
        are then its own); None: a cluster of this sweep's own, ended when it ends.
    batch_size : int or None
        Points a task; default :data:`DEFAULT_BATCH`, fewer so that every worker gets 4 tasks.
    timeout : float
        A point's wall-time limit (s).
    subset : list of int or None
        For a sweep over some points of another (``points`` are those): their ids there, part of
        the sweep's identity.
    """
    if on is None:
        with SweepWorkers(workers, scheduler, retries) as on:
            return run_sweep(scenario, axes, points, out_dir, batch_size=batch_size, timeout=timeout, samples=samples,
                             seed=seed, csv=csv, progress=progress, after=after, subset=subset, on=on)
    from distributed import KilledWorker, as_completed
    out_dir = Path(out_dir)
    scenario = scenario.resolved()  # its built-in FMUs made where missing or stale
    spec = SweepSpec.of(scenario, timeout)
    identity = sweep_identity(scenario, axes, samples, seed, spec, subset)
    out_dir.mkdir(parents=True, exist_ok=True)
    stop = on.stop
    bar = None
    computed = {"points": 0, "steps": 0, "point_s": 0.0, "loop_s": 0.0}
    started = time.perf_counter()
    with output_lock(out_dir), _stopping(stop):
        old = check_identity(out_dir / "sweep.json", identity)
        parts = out_dir / "points"
        parts.mkdir(parents=True, exist_ok=True)
        done_table = read_parts(parts, len(points), axes)
        done = set(done_table.column("id").to_pylist()) if done_table is not None else set()
        if old is not None and old.get("point_timeout_s", identity["point_timeout_s"]) != identity["point_timeout_s"]:
            # another time limit: the points that ran out of time are computed again under it
            statuses = done_table.column("status").to_pylist()
            done -= {pid for pid, status in zip(done_table.column("id").to_pylist(), statuses) if status == "timeout"}
        pending = [pid for pid in range(len(points)) if pid not in done]
        client = on.client()
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        size = batch_size or max(1, min(DEFAULT_BATCH, math.ceil(len(pending) / (4 * n_workers))))
        batches = [pending[i:i + size] for i in range(0, len(pending), size)]
        show = progress if progress is not None else sys.stderr.isatty()
        if show:
            from tqdm import tqdm
            bar = tqdm(total=len(points), initial=len(done), unit="point", file=sys.stderr, mininterval=0.5)
        token = digest(json.dumps(identity, sort_keys=True))[:12]
        # the spec as a task, not scattered data: a worker that dies with it does not lose it (the
        # scheduler computes it again); the workers get it once from each other
        specs = [client.submit(_spec, spec, pure=False, key=f"dipole-sweep-spec-{token}-0")]
        sent, attempts, cancelled = {}, {}, {}

        def submit(batch):
            attempt = attempts[tuple(batch)] = attempts.get(tuple(batch), -1) + 1
            if specs[-1].status in ("cancelled", "lost", "error"):  # Dask lost the spec itself: sent again
                specs.append(client.submit(_spec, spec, pure=False, key=f"dipole-sweep-spec-{token}-{len(specs)}"))
            # in the order of the points (tasks sent together would otherwise tie, in no set order)
            future = client.submit(run_batch, specs[-1], [(pid, points[pid]) for pid in batch],
                                   retries=on.retries, pure=False, priority=-batch[0],
                                   key=f"dipole-sweep-{token}-{batch[0]}-{batch[-1]}-{len(batch)}-{attempt}")
            sent[future.key] = future, batch
            return future

        def finished(future):
            """Write what a finished (or failed) batch gave; False if it was sent again."""
            _, batch = sent.pop(future.key)
            if future.status == "finished":
                rows = future.result()
            elif (future.status == "cancelled" or _spec_lost(future)) and (
                    cancelled.get(tuple(batch), 0) < MAX_CANCELLED):
                # Dask dropped the task (a lost dependency, say), or the spec it needs was on workers
                # that died (points crashing them): no verdict on its points; sent again (the spec too)
                cancelled[tuple(batch)] = cancelled.get(tuple(batch), 0) + 1
                queue.add(submit(batch))
                return False
            elif len(batch) > 1:  # the batch failed: its points one by one, so that only the bad one fails
                for pid in batch:
                    queue.add(submit([pid]))
                return False
            else:
                exc = future.exception() if future.status == "error" else _cancellation(future)
                rows = lost_rows(batch, f"{type(exc).__name__}: {exc}",
                                 "worker lost" if isinstance(exc, KilledWorker) else "failed")
            written.extend(rows)
            for _, row in rows:  # (this run's points: the throughput)
                computed["points"] += 1
                computed["steps"] += row["steps"] or 0
                computed["point_s"] += row["wall_time_s"] or 0.0
                computed["loop_s"] += row.get(LOOP_TIME) or 0.0
            if bar is not None:
                bar.update(len(rows))
            return True

        def write(at_once=False):
            """The rows received as one part, every :data:`PART_S` (a part a batch made thousands of
            files, each read again at the end: minutes, a signal unanswered meanwhile)."""
            nonlocal last_part
            if written and (at_once or time.monotonic() - last_part >= PART_S):
                tables.append(write_part(parts, axes, points, written))
                written.clear()
                last_part = time.monotonic()

        # (the first batch's rows at once, then a part a PART_S at most)
        written, tables, last_part = [], [done_table] if done_table is not None else [], -math.inf
        failed_futures = []
        todo = iter(batches)
        # a few tasks a worker sent at a time, more as they end (all sent at once, a large sweep took
        # minutes to send them, a signal unanswered meanwhile): a signal is seen between any two
        in_flight = IN_FLIGHT * n_workers
        queue = as_completed()
        # local workers started again since a task last ended (workers that cannot start: see below)
        restarted, look = 0, time.monotonic() + WORKERS_LOOK_S
        # the client waits in short sleeps, not in Dask's blocking iteration: a signal is seen at once
        while not stop:
            while len(sent) < in_flight and not stop:
                batch = next(todo, None)
                if batch is None:
                    break
                queue.add(submit(batch))
            if queue.is_empty():
                break
            write()
            if not queue.has_ready():
                if time.monotonic() >= look:
                    restarted += on.revive()
                    look = time.monotonic() + WORKERS_LOOK_S
                    if restarted > n_workers * (on.retries + 1) + MAX_RESTARTS:
                        # no task ends however often they are started: the points still to do are lost
                        lost = list(sent.values())
                        client.cancel([f for f, _ in lost])
                        for _, batch in lost + [(None, b) for b in todo]:
                            written.extend(lost_rows(batch, f"the sweep's local workers died {restarted} times "
                                                            "while starting, and no task ended"))
                        sent.clear()
                        break
                time.sleep(0.02)
                continue
            restarted = 0
            for future in queue.next_batch(block=False):
                if future.status != "finished":
                    # held to the end: releasing a failed task while its points run again made Dask
                    # cancel them now and then ("cancelled", no exception)
                    failed_futures.append(future)
                finished(future)
                if stop:  # (the rest of these: below)
                    break
        if stop:
            # every point whose result reached the client is written; the rest is computed on resume
            for future, batch in list(sent.values()):
                if future.status == "finished":
                    finished(future)
            client.cancel([f for f, _ in sent.values()])
        write(at_once=True)
        if bar is not None:
            bar.close()
        # every row, from what was read and written (not read again: thousands of parts, minutes)
        import pyarrow as pa
        table = latest_rows(pa.concat_tables(tables)) if tables else None
        files = part_files(parts)
        if len(files) > CONSOLIDATE_PARTS:
            consolidate_parts(parts, table, files)
        wall = time.perf_counter() - started
        summary = summarize_sweep(table, len(points), scenario, wall, n_workers, size)
        summary["throughput"] = throughput(computed, wall)
        summary["resumed"] = len(done)
        summary["interrupted_by"] = stop.get("signal")
        if table is not None:
            import pyarrow.csv as pacsv
            import pyarrow.parquet as pq
            write_atomically(out_dir / "points.parquet", lambda f: pq.write_table(table, f))
            if csv:
                write_atomically(out_dir / "points.csv", lambda f: pacsv.write_csv(table, f))
        write_json(out_dir / "summary.json", summary)
        if after is not None and table is not None and not stop:
            after(table, summary)
    return summary


def throughput(computed, wall):
    """What this run computed, per second of the sweep's wall time: ``points_per_s``, ``steps_per_s``
    (the points' communication steps), and ``loop_share``, the share of the points' own time spent in
    their step loops (the rest: instances, initialization, the Python around each point)."""
    return {"points": computed["points"], "steps": computed["steps"],
            "points_per_s": computed["points"] / wall if wall > 0 else None,
            "steps_per_s": computed["steps"] / wall if wall > 0 else None,
            "loop_share": computed["loop_s"] / computed["point_s"] if computed["point_s"] > 0 else None}


def summarize_sweep(table, total, scenario, wall, workers, batch_size, worst=10):
    """Counts, the fraction converged and the worst points of the rows written (in table
    operations: a million rows in a fraction of a second)."""
    import pyarrow.compute as pc
    done = table.num_rows if table is not None else 0
    statuses, converged, slowest, not_converged = {}, 0, [], []
    if done:
        for count in pc.value_counts(table.column("status")).to_pylist():  # (in the order first met)
            statuses[count["values"]] = count["counts"]
        ok = pc.fill_null(table.column("converged"), False)
        converged = pc.sum(ok).as_py() or 0
        reached = table.filter(ok)
        slowest = reached.take(pc.sort_indices(reached, [("time_to_goal", "descending")])[:worst]).to_pylist()
        not_converged = table.filter(pc.invert(ok)).slice(0, worst).to_pylist()
    return {"scenario": scenario.name, "backend": scenario.backend, "points": total, "done": done,
            "statuses": statuses, "fraction_converged": converged / done if done else None,
            "worst_not_converged": not_converged, "slowest_converged": slowest, "wall_time_s": wall,
            "workers": workers, "batch_size": batch_size}
