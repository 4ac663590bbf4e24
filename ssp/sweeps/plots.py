"""A sweep's plots: a heatmap for two varied parameters, lines for one, histogram and ECDF for
sampled ones (one figure per output, of its rms)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_sweep(out: Path, rows: list[dict], design, outputs: list[str], metric: str = "rms") -> list[Path]:
    made = []
    for o in outputs:
        col = f"{o}.{metric}"
        y = np.array([r[col] for r in rows], dtype=float)
        names = list(design.vary)
        if design.sample:
            made.append(_distribution(out / f"{o}.{metric}.hist.png", y, col))
        elif len(names) == 2:
            made.append(_heatmap(out / f"{o}.{metric}.heatmap.png", rows, names, col))
        elif len(names) == 1:
            made.append(_lines(out / f"{o}.lines.png", rows, names[0], o))
    return made


def _heatmap(path, rows, names, col):
    plt = _plt()
    a, b = names
    xs, ys = sorted({r[a] for r in rows}), sorted({r[b] for r in rows})
    z = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        z[ys.index(r[b]), xs.index(r[a])] = r[col]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(z, origin="lower", aspect="auto")
    ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
    ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
    ax.set_xlabel(a)
    ax.set_ylabel(b)
    fig.colorbar(im, ax=ax, label=col)
    return _save(fig, path)


def _lines(path, rows, name, output):
    plt = _plt()
    rows = sorted(rows, key=lambda r: r[name])
    x = [r[name] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    for m in ("final", "mean", "rms", "min", "max"):
        ax.plot(x, [r[f"{output}.{m}"] for r in rows], marker="o", label=m)
    ax.set_xlabel(name)
    ax.set_ylabel(output)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _distribution(path, y, col):
    plt = _plt()
    y = np.sort(y[np.isfinite(y)])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    if len(y):
        a1.hist(y, bins=max(5, min(30, len(y) // 3)))
        a2.step(y, np.arange(1, len(y) + 1) / len(y), where="post")
    a1.set_xlabel(col)
    a1.set_ylabel("cases")
    a2.set_xlabel(col)
    a2.set_ylabel("ECDF")
    a2.grid(True, alpha=0.3)
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    _plt().close(fig)
    return path
