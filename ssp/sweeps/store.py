"""A sweep's folder: DIR/sweep.json (what was asked), DIR/cases.csv (one row per case, appended
as cases finish, rewritten in case order at the end), DIR/cases.parquet, DIR/summary.json.

Floats are written as repr (shortest round trip): a row read back is the row written, bit for
bit, which is what ``--resume`` relies on."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from ..metrics import is_metric, parse
from .design import METRICS, REFERENCE_METRIC


def output_columns(output: str, referenced: tuple = ()) -> list[str]:
    """An --output's columns: a signal's statistics (and its nrmse_pct when it is one of the
    ``referenced`` outputs), or a study metric's keys (ssp/metrics.py)."""
    if is_metric(output):
        return parse(output).keys
    return [f"{output}.{m}" for m in (*METRICS, *((REFERENCE_METRIC,) if output in referenced else ()))]


def columns(names: list[str], outputs: list[str], referenced: tuple = ()) -> list[str]:
    """case, the design's names, status, error, each output's columns (output_columns)."""
    return ["case", *names, "status", "error", *[c for o in outputs for c in output_columns(o, referenced)]]


def _cell(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def _value(col: str, text: str):
    if col in ("status", "error", "master"):
        return text
    if col == "case":
        return int(text)
    if text in ("true", "false"):
        return text == "true"
    return math.nan if text == "" else float(text)


class Store:
    """The rows of one sweep in ``out`` (columns: ``columns(names, outputs)``)."""

    def __init__(self, out: Path | None, names: list[str], outputs: list[str], spec: dict, resume: bool,
                 referenced: tuple = ()):
        self.cols = columns(names, outputs, referenced)
        self.rows: dict[int, dict] = {}
        self.out = None if out is None else Path(out)
        self._fh = None
        if self.out is None:                 # rows in memory only
            return
        self.csv = self.out / "cases.csv"
        self.out.mkdir(parents=True, exist_ok=True)
        spec_path = self.out / "sweep.json"
        if resume and spec_path.exists():
            old = json.loads(spec_path.read_text())
            if old != json.loads(json.dumps(spec)):
                raise ValueError(f"--resume: {spec_path} describes another sweep "
                                 "(system, stop, step, master, design or outputs differ)")
            self.rows = self._read()
        spec_path.write_text(json.dumps(spec, indent=2) + "\n")
        self._rewrite()                      # drops a torn last line of an interrupted run
        self._fh = open(self.csv, "a", newline="")
        self._w = csv.writer(self._fh)

    def _read(self) -> dict[int, dict]:
        if not self.csv.exists():
            return {}
        rows = {}
        with open(self.csv, newline="") as fh:
            r = csv.reader(fh)
            header = next(r, None)
            if header != self.cols:
                return {}
            for cells in r:
                if len(cells) == len(self.cols):
                    row = {c: _value(c, t) for c, t in zip(self.cols, cells)}
                    rows[row["case"]] = row
        return rows

    def _rewrite(self) -> None:
        with open(self.csv, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self.cols)
            for i in sorted(self.rows):
                w.writerow([_cell(self.rows[i].get(c, math.nan)) for c in self.cols])

    def add(self, row: dict) -> None:
        """Record one finished case (a case already recorded is not counted again)."""
        if row["case"] in self.rows:
            return
        self.rows[row["case"]] = row
        if self._fh is None:
            return
        self._w.writerow([_cell(row.get(c, math.nan)) for c in self.cols])
        self._fh.flush()

    def finish(self, summary: dict) -> None:
        """Rows in case order to cases.csv and cases.parquet; summary.json."""
        if self._fh is None:
            return
        self._fh.close()
        self._rewrite()
        import pyarrow as pa
        import pyarrow.parquet as pq
        data = {c: [self.rows[i].get(c, math.nan) for i in sorted(self.rows)] for c in self.cols}
        pq.write_table(pa.table(data), self.out / "cases.parquet")
        (self.out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")

    def ordered(self) -> list[dict]:
        return [self.rows[i] for i in sorted(self.rows)]

    def close(self) -> None:
        if self._fh is not None and not self._fh.closed:
            self._fh.close()
