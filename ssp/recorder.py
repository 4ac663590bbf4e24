"""Result storage and CSV output."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import os
from pathlib import Path

import numpy as np


@dataclass
class Result:
    """Recorded co-simulation results.

    ``time`` has shape (n,), ``data`` has shape (n, len(columns)); column ``i`` of
    ``data`` holds the signal named ``columns[i]``.  ``stats``: what the master
    did (at least ``master``, ``accepted`` and ``rejected`` macro steps; the
    adaptive master adds its step sizes and counts, see docs/masters.md).
    ``wall_time_s``: the whole run (instantiation and initialisation too);
    ``loop_time_s``: the master's loop over the communication points alone.
    ``energy``: per power bond of the system, its energy residual (docs/masters.md, "Power
    bonds"); ``plausibility``: the warnings the components logged (variable, value, bound).
    """

    time: np.ndarray
    columns: list[str]
    data: np.ndarray
    wall_time_s: float = 0.0
    meta: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    loop_time_s: float = 0.0
    energy: dict = field(default_factory=dict)     # power bonds' residuals (ssp/masters/energy.py)
    plausibility: list = field(default_factory=list)   # the components' plausibility warnings
    verdict: object = None     # masters.verdict.Verdict: ok / warning / diverged and why
    units: dict = field(default_factory=dict)      # column -> its unit ("" where it declares none)

    def __post_init__(self):
        self._index = {c: i for i, c in enumerate(self.columns)}

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise KeyError(f"no column {name!r} in result") from None

    def __contains__(self, name: str) -> bool:
        return name == "time" or name in self._index

    def __len__(self) -> int:
        return len(self.time)

    def select(self, names: list[str]) -> Result:
        """The same result with only the columns ``names`` (in that order)."""
        missing = [n for n in names if n not in self._index]
        if missing:
            raise KeyError(f"no column {missing[0]!r} in result")
        idx = [self._index[n] for n in names]
        return replace(self, columns=list(names), data=self.data[:, idx],
                       units={n: self.units.get(n, "") for n in names})

    def sidecar(self) -> dict:
        """What the CSV's JSON sidecar holds: the columns with their units, what ran (meta) and
        the verdict."""
        v = self.verdict
        return {"columns": ["time", *self.columns], "units": {"time": "s", **self.units}, **self.meta,
                "status": v.status if v is not None else "ok", "reasons": list(v.reasons) if v is not None else []}

    def to_csv(self, path, sidecar: bool = True, extra: dict | None = None) -> Path:
        """X.csv (``time,<columns>``, floats as repr: read back bit for bit) and, with ``sidecar``,
        X.json next to it: ``sidecar()`` and ``extra`` (the units live there, the column names
        stay as they are; docs/api.md).  Both written whole or not at all."""
        out = write_csv(path, self.time, self.columns, self.data)
        if sidecar:
            write_json(Path(path).with_suffix(".json"), {**self.sidecar(), **(extra or {})})
        return out

    def to_dataframe(self):
        """A pandas DataFrame: the columns by name, indexed by time [s]; ``df.attrs`` holds
        ``units`` and ``meta``.  pandas is an optional dependency: pip install hydroleg[pandas]."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Result.to_dataframe needs pandas: pip install hydroleg[pandas]") from None
        df = pd.DataFrame(self.data, columns=self.columns, index=pd.Index(self.time, name="time"))
        df.attrs.update(units=dict(self.units), meta=dict(self.meta))
        return df


def write_csv(path, time: np.ndarray, columns: list[str], data: np.ndarray) -> Path:
    """Write ``time,<columns>`` CSV with shortest round-trip (repr) float formatting, to a
    temporary file next to ``path`` renamed onto it when complete (an earlier file survives a
    failure)."""
    path = Path(path)
    for c in columns:
        if "," in c or "\n" in c or '"' in c:
            raise ValueError(f"column name {c!r} cannot be written to CSV")
    table = np.column_stack([np.asarray(time, dtype=np.float64),
                             np.asarray(data, dtype=np.float64).reshape(len(time), len(columns))])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", newline="\n", encoding="utf-8") as f:
            f.write(",".join(["time", *columns]) + "\n")
            for row in table.tolist():
                f.write(",".join(map(repr, row)) + "\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_json(path, doc: dict) -> Path:
    """``doc`` as JSON, to a temporary file renamed onto ``path`` when complete."""
    import json
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(doc, indent=1, default=str) + "\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def read_csv(path) -> Result:
    """Read a CSV written by :func:`write_csv` back into a :class:`Result`."""
    path = Path(path)
    with open(path, encoding="utf-8") as f:
        header = f.readline().rstrip("\n").split(",")
    if not header or header[0] != "time":
        raise ValueError(f"{path}: first column must be 'time'")
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64)
    return Result(table[:, 0].copy(), header[1:], table[:, 1:].copy())


class Recorder:
    """Preallocated in-memory recorder: row ``k`` = [time, signals...] of communication
    point ``k * every`` (every = 1: all of them; larger for long runs, e.g. soaks)."""

    def __init__(self, every: int = 1, on_row=None):
        if every < 1:
            raise ValueError("every must be >= 1")
        self.every = int(every)
        self.on_row = on_row          # called as on_row(time, row) after each recorded row
        self.columns: list[str] = []
        self.buffer: np.ndarray | None = None
        self.n_rows = 0

    def allocate(self, columns: list[str], n_rows: int) -> np.ndarray:
        self.columns = list(columns)
        self.buffer = np.full((n_rows, 1 + len(columns)), np.nan, dtype=np.float64)
        self.n_rows = 0
        return self.buffer

    def result(self, n_rows: int | None = None, wall_time_s: float = 0.0) -> Result:
        n = self.n_rows if n_rows is None else n_rows
        buf = self.buffer[:n]
        return Result(buf[:, 0], list(self.columns), buf[:, 1:], wall_time_s)
