"""The files of a sweep's output folder: ``sweep.json`` (what the sweep is: a folder holding another
sweep is refused, naming what changed) and ``points/part-<first>-<last>.parquet`` (the rows of the
finished points, each file written beside and renamed into place), read back by point id."""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

from ..errors import ResultWriteError
from ..files import replaced_atomically
from .points import SweepError
from .rows import OUTCOME_COLUMNS, STATUSES


def digest(text):
    return hashlib.sha256(text.encode()).hexdigest()


def sweep_identity(scenario, axes, samples, seed, spec, subset=None):
    """What makes two sweeps the same: compared when a folder is reused (``subset``: the ids, in the
    sweep they come from, of the points of a sweep over some of its points)."""
    source = Path(scenario.path)  # a TOML or an SSP archive: its bytes
    scenario_digest = hashlib.sha256(source.read_bytes()).hexdigest() if source.is_file() else digest(str(source))
    return {"scenario": {"name": scenario.name, "file_sha256": scenario_digest, "master": scenario.master,
                         "step": scenario.step, "stop_time": scenario.stop_time,
                         "parameters": {c.name: {k: v for k, v in sorted(c.start_values.items())}
                                        for c in scenario.components}},
            "grid": {"axes": [a.spec() for a in axes], "samples": samples, "seed": seed if samples else None,
                     **({"subset_sha256": digest(json.dumps(list(subset)))} if subset is not None else {})},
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
    """The rows of finished points (``(id, row)``) as one Parquet file, named by their first and
    last ids (``part-<first>-<last>.parquet``, ``-<n>`` added where a part of that name exists: a
    point computed again, after a time limit changed, is in the newer file); returns them as a
    pyarrow Table."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    records = [{"id": pid, **points[pid], **row} for pid, row in rows]
    table = pa.Table.from_pylist(records, schema=_schema(axes))
    ids = [pid for pid, _ in rows]
    write_table_part(folder, table, f"part-{min(ids):08d}-{max(ids):08d}")
    return table


def write_table_part(folder, table, name):
    """``table`` as the part ``<name>.parquet`` of ``folder`` (``<name>-<n>.parquet`` where that
    exists); its path."""
    import pyarrow.parquet as pq
    path, n = folder / f"{name}.parquet", 1
    while path.exists():
        path, n = folder / f"{name}-{n}.parquet", n + 1
    write_atomically(path, lambda f: pq.write_table(table, f))
    return path


def part_files(folder):
    """The parts in ``folder``, the oldest first."""
    folder = Path(folder)
    return sorted(folder.glob("part-*.parquet"), key=lambda f: (f.stat().st_mtime_ns, f.name)) \
        if folder.is_dir() else []


def consolidate_parts(folder, table, files):
    """Replace the parts ``files`` (every part of ``folder``) by one holding ``table`` (their rows,
    one per point): a resume reads one file, not the thousands a long sweep wrote. The new part is
    written first (the newest wins), the old ones removed after."""
    ids = table.column("id")
    new = write_table_part(Path(folder), table, f"part-{ids[0].as_py():08d}-{ids[-1].as_py():08d}")
    for f in files:
        if f != new:
            f.unlink(missing_ok=True)


def latest_rows(table):
    """One row per point id, the last of each (the part written last wins), by point id."""
    import numpy as np
    import pyarrow as pa
    ids = table.column("id").to_numpy()
    _, last = np.unique(ids[::-1], return_index=True)
    return table.take(pa.array(len(ids) - 1 - last))


def write_atomically(path, write):
    """``write(file)`` into ``path`` atomically; a failure (a full disk) names the file."""
    try:
        with replaced_atomically(path) as f:
            write(f)
    except OSError as exc:
        raise ResultWriteError(f"{path}: cannot write: {exc.strerror or exc}") from None


def read_parts(folder, total=None, axes=None):
    """Every row written so far, one per point id (the file written last wins): a pyarrow Table by
    point id, or None.

    With ``total`` (the sweep's number of points) and ``axes`` (its axes) a part that is not the
    sweep's (unreadable, other columns, ids missing or outside 0 .. total - 1, a status no point
    has) raises SweepError naming the file."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq
    files = part_files(folder)
    if not files:
        return None
    schema = _schema(axes) if axes is not None else None
    tables = []
    for f in files:
        try:
            if not f.is_file():
                raise ValueError("not a file")
            table = pq.read_table(f)
        except (OSError, ValueError, pa.ArrowException) as exc:
            raise SweepError(f"{f}: not a part of this sweep ({' '.join(str(exc).split())[:200]}); remove it to "
                             "compute its points again") from None
        expected = schema or (tables[0].schema if tables else None)
        if expected is not None and table.schema != expected:
            raise SweepError(f"{f}: not a part of this sweep (its columns are not this sweep's); remove it to "
                             "compute its points again")
        ids = table.column("id") if "id" in table.column_names else None
        if ids is None or not pa.types.is_integer(ids.type) or ids.null_count:
            raise SweepError(f"{f}: not a part of this sweep (no whole-number point id in every row); remove it to "
                             "compute its points again")
        if total is not None and len(ids) and not (0 <= pc.min(ids).as_py() and pc.max(ids).as_py() < total):
            raise SweepError(f"{f}: holds point ids outside this sweep's 0 .. {total - 1}; remove it to compute its "
                             "points again")
        if schema is not None:
            foreign = pc.unique(table.column("status")).to_pylist()
            foreign = [s for s in foreign if s not in STATUSES]
            if foreign:
                raise SweepError(f"{f}: not a part of this sweep (status {foreign[0]!r}, which no point has); remove "
                                 "it to compute its points again")
        tables.append(table)
    return latest_rows(pa.concat_tables(tables))
