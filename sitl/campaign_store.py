"""A campaign's results: a directory of small Parquet files, one per batch of finished runs.

Each batch is written to a temporary name and renamed into place, so a file is either
whole or absent: a campaign killed at any moment keeps every batch written before.
:func:`load` reads them all as one table (types promoted across batches: a metric that is
null in one batch and a number in another is a number), :func:`done_ids` the runs that
finished without an error (what ``--resume`` skips). pyarrow reads the directory too:
``pyarrow.dataset.dataset(DIR)``, or ``pyarrow.parquet.read_table(DIR)``.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Iterable

import pyarrow as pa
import pyarrow.parquet as pq

PART_GLOB = "part-*.parquet"


def _column(values: list[Any]) -> pa.Array:
    kinds = {type(v) for v in values if v is not None}
    if not kinds:
        return pa.nulls(len(values), pa.float64())
    if str in kinds:
        return pa.array([None if v is None else str(v) for v in values], pa.string())
    if kinds == {bool}:
        return pa.array(values, pa.bool_())
    if kinds == {int}:
        return pa.array(values, pa.int64())
    return pa.array([None if v is None else float(v) for v in values], pa.float64())


def to_table(rows: list[dict[str, Any]]) -> pa.Table:
    names = list(dict.fromkeys(k for r in rows for k in r))
    return pa.table({n: _column([r.get(n) for r in rows]) for n in names})


def write_batch(out: str | Path, rows: list[dict[str, Any]]) -> Path | None:
    """Write ``rows`` as one new part file of ``out`` (a directory); return its path."""
    if not rows:
        return None
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"part-{time.time_ns()}-{os.getpid()}.parquet"
    tmp = path.with_name("." + path.name + ".tmp")
    pq.write_table(to_table(rows), tmp)
    os.replace(tmp, path)
    return path


def parts(out: str | Path) -> list[Path]:
    p = Path(out)
    if p.is_file():
        return [p]
    return sorted(p.glob(PART_GLOB)) if p.is_dir() else []


def load(out: str | Path) -> pa.Table | None:
    """Every row of a results directory (or one Parquet file), None if there are none."""
    tables = [pq.read_table(f) for f in parts(out)]
    if not tables:
        return None
    return pa.concat_tables(tables, promote_options="permissive")


def rows(out: str | Path) -> list[dict[str, Any]]:
    t = load(out)
    return t.to_pylist() if t is not None else []


def done_ids(out: str | Path) -> set[str]:
    """The run ids that finished without an error."""
    t = load(out)
    if t is None or "run_id" not in t.column_names:
        return set()
    errors = t.column("error").to_pylist() if "error" in t.column_names else [None] * t.num_rows
    return {rid for rid, e in zip(t.column("run_id").to_pylist(), errors) if not e}


def unique_latest(all_rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per run id (a run repeated after an error: its last row)."""
    by_id: dict[str, dict[str, Any]] = {}
    for r in all_rows:
        prev = by_id.get(r["run_id"])
        if prev is None or not r.get("error") or prev.get("error"):
            by_id[r["run_id"]] = r
    return list(by_id.values())
