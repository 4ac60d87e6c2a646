"""results.parquet: the campaign's table as typed columns (issue 28 item 3), on ``--parquet``.

The same rows as results.csv, written after it from the whole table (so a resumed
campaign's file holds every case), with each column's type from results.csv's sidecar
schema (:func:`rigs.campaign.report.table_schema`): a ``number`` column is float64 (a
blank cell, e.g. a requirement the run did not judge, is null), an ``integer`` one int64,
the rest strings; each field's ``unit`` and ``description`` are in the field's Parquet
metadata, the schema itself in the file's (``golfrig.schema``). Needs pyarrow (the
``parquet`` extra); :class:`ParquetUnavailable` says so when it is missing.
"""

from __future__ import annotations

import json
from pathlib import Path

from rigs.outputs.atomic import atomic_path

PARQUET = "results.parquet"


class ParquetUnavailable(RuntimeError):
    """--parquet without pyarrow installed."""


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise ParquetUnavailable(
            "--parquet needs pyarrow: pip install 'golfrig[parquet]' (results.csv and its "
            "schema are written either way)") from None
    return pyarrow


def require_parquet() -> None:
    """Raise :class:`ParquetUnavailable` now, before any case runs, if pyarrow is missing."""
    _pyarrow()


def _cell(text, kind):
    if text in ("", None):
        return None
    if kind == "number":
        return float(text)
    if kind == "integer":
        return int(text)
    return str(text)


def write_parquet(path: Path, rows, schema: dict) -> Path:
    """Write ``rows`` (results.csv's, dicts of strings) to ``path`` typed by ``schema`` (a
    Frictionless Table Schema, :func:`rigs.campaign.report.table_schema`), atomically."""
    pa = _pyarrow()
    kinds = {"number": pa.float64(), "integer": pa.int64()}
    fields, arrays = [], []
    for f in schema["fields"]:
        meta = {"description": f.get("description", "")}
        if f.get("unit"):
            meta["unit"] = f["unit"]
        kind = kinds.get(f["type"], pa.string())
        fields.append(pa.field(f["name"], kind, nullable=True, metadata=meta))
        arrays.append(pa.array([_cell(r.get(f["name"]), f["type"]) for r in rows], type=kind))
    table = pa.Table.from_arrays(arrays, schema=pa.schema(
        fields, metadata={"golfrig.schema": json.dumps(schema)}))
    with atomic_path(Path(path)) as tmp:
        pa.parquet.write_table(table, tmp)
    return Path(path)
