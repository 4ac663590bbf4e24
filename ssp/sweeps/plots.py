"""A sweep's plots: a heatmap for two varied parameters (each cell's value written in it), lines
for one, histogram and ECDF for sampled ones, a tornado chart for one-at-a-time designs (one
figure per output: a signal's rms, or its nrmse_pct when the sweep had a reference; each key of
a study metric, ssp/metrics.py).  Titles name the system's quantity; axes carry units."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..metrics import is_metric, parse, units_of


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_sweep(out: Path, rows: list[dict], design, outputs: list[str], metric: str = "rms",
               units: dict | None = None) -> list[Path]:
    units = units or {}
    made = []
    for o in outputs:
        if is_metric(o):
            cols = parse(o).keys
        else:
            cols = [f"{o}.nrmse_pct" if f"{o}.nrmse_pct" in rows[0] else f"{o}.{metric}"]
        for col in cols:
            made += _plot_column(out, rows, design, col, _with_unit(col, units_of(col, units.get)), units)
    return made


def _plot_column(out: Path, rows: list[dict], design, col: str, label: str, units: dict) -> list[Path]:
    y = np.array([r[col] for r in rows], dtype=float)
    names = [n for n in design.vary if len({str(r[n]) for r in rows}) > 1]
    axis = {n: _with_unit(n, units.get(n, "")) for n in names}
    if design.oat:
        return [tornado(out / f"{col}.tornado.png", rows, list(design.oat), col, label)]
    if design.sample:
        return [_distribution(out / f"{col}.hist.png", y, label)]
    if len(names) == 2:
        return [_heatmap(out / f"{col}.heatmap.png", rows, names, col, label, axis)]
    if len(names) == 1:
        return [_lines(out / f"{col}.lines.png", rows, names[0], col, label, axis[names[0]])]
    return []


def _with_unit(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit and unit != "1" else name


def sensitivities(rows: list[dict], names: list[str], col: str) -> list[tuple[str, float, float]]:
    """One at a time (rows in Design order: the baseline, then each name's lo and hi): per
    name, the change of ``col`` from the baseline at lo and at hi; the largest swing first."""
    y0 = rows[0][col]
    out = [(n, rows[1 + 2 * k][col] - y0, rows[2 + 2 * k][col] - y0) for k, n in enumerate(names)]
    return sorted(out, key=lambda s: -abs(s[2] - s[1]) if np.isfinite(s[2] - s[1]) else 0.0)


def tornado(path: Path, rows: list[dict], names: list[str], col: str, label: str | None = None) -> Path:
    plt = _plt()
    sens = sensitivities(rows, names, col)[::-1]          # the largest at the top
    fig, ax = plt.subplots(figsize=(7, 1.2 + 0.45 * len(sens)))
    ys = np.arange(len(sens))
    ax.barh(ys - 0.2, [s[1] for s in sens], height=0.4, color="tab:blue", label="parameter at its low value")
    ax.barh(ys + 0.2, [s[2] for s in sens], height=0.4, color="tab:orange", label="parameter at its high value")
    ax.set_yticks(ys, [s[0] for s in sens])
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel(f"change of {label or col} from the baseline ({rows[0][col]:.4g})")
    ax.set_title(f"{col}: one parameter at a time")
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _heatmap(path, rows, names, col, label, axis):
    plt = _plt()
    a, b = names
    xs, ys = sorted({r[a] for r in rows}), sorted({r[b] for r in rows})
    z = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        z[ys.index(r[b]), xs.index(r[a])] = r[col]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(z, origin="lower", aspect="auto")
    mid = np.nanmean(z) if np.isfinite(z).any() else 0.0
    for (i, j), v in np.ndenumerate(z):   # each cell's value, readable on its colour
        ax.text(j, i, "-" if not np.isfinite(v) else f"{v:.3g}", ha="center", va="center", fontsize=7,
                color="white" if np.isfinite(v) and v < mid else "black")
    ax.set_xticks(range(len(xs)), [_label(v) for v in xs])
    ax.set_yticks(range(len(ys)), [_label(v) for v in ys])
    ax.set_xlabel(axis[a])
    ax.set_ylabel(axis[b])
    ax.set_title(f"{col} over {a} x {b}")
    fig.colorbar(im, ax=ax, label=label)
    return _save(fig, path)


def _lines(path, rows, name, col, label, xlabel):
    plt = _plt()
    rows = sorted(rows, key=lambda r: r[name])
    x = [r[name] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    output, _, stat = col.rpartition(".")
    stats = ("final", "mean", "rms", "min", "max") if stat in ("rms", "nrmse_pct") and f"{output}.final" in rows[0] \
        else (stat,)
    for m in stats:
        ax.plot(x, [r[f"{output}.{m}"] for r in rows], marker="o", label=m)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(label if len(stats) == 1 else _with_unit(output, label.rpartition("[")[2].rstrip("]")
                                                           if "[" in label else ""))
    ax.set_title(f"{col if len(stats) == 1 else output} over {name}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _distribution(path, y, label):
    plt = _plt()
    y = np.sort(y[np.isfinite(y)])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    if len(y):
        a1.hist(y, bins=max(5, min(30, len(y) // 3)))
        a2.step(y, np.arange(1, len(y) + 1) / len(y), where="post")
    a1.set_xlabel(label)
    a1.set_ylabel("cases")
    a2.set_xlabel(label)
    a2.set_ylabel("ECDF")
    a2.grid(True, alpha=0.3)
    fig.suptitle(f"{label}: {len(y)} cases")
    return _save(fig, path)


def _label(v) -> str:
    return f"{v:g}" if isinstance(v, (int, float)) else str(v)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    _plt().close(fig)
    return path
