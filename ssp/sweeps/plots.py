"""A sweep's plots: a heatmap for two varied parameters, lines for one, histogram and ECDF for
sampled ones, a tornado chart for one-at-a-time designs (one figure per output, of its rms, or
of its nrmse_pct when the sweep had a reference)."""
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
        col = f"{o}.nrmse_pct" if f"{o}.nrmse_pct" in rows[0] else f"{o}.{metric}"
        y = np.array([r[col] for r in rows], dtype=float)
        names = [n for n in design.vary if len({str(r[n]) for r in rows}) > 1]
        if design.oat:
            made.append(tornado(out / f"{col}.tornado.png", rows, list(design.oat), col))
        elif design.sample:
            made.append(_distribution(out / f"{o}.{metric}.hist.png", y, col))
        elif len(names) == 2:
            made.append(_heatmap(out / f"{o}.{metric}.heatmap.png", rows, names, col))
        elif len(names) == 1:
            made.append(_lines(out / f"{o}.lines.png", rows, names[0], o))
    return made


def sensitivities(rows: list[dict], names: list[str], col: str) -> list[tuple[str, float, float]]:
    """One at a time (rows in Design order: the baseline, then each name's lo and hi): per
    name, the change of ``col`` from the baseline at lo and at hi; the largest swing first."""
    y0 = rows[0][col]
    out = [(n, rows[1 + 2 * k][col] - y0, rows[2 + 2 * k][col] - y0) for k, n in enumerate(names)]
    return sorted(out, key=lambda s: -abs(s[2] - s[1]) if np.isfinite(s[2] - s[1]) else 0.0)


def tornado(path: Path, rows: list[dict], names: list[str], col: str) -> Path:
    plt = _plt()
    sens = sensitivities(rows, names, col)[::-1]          # the largest at the top
    fig, ax = plt.subplots(figsize=(7, 1.2 + 0.45 * len(sens)))
    ys = np.arange(len(sens))
    ax.barh(ys - 0.2, [s[1] for s in sens], height=0.4, color="tab:blue", label="parameter at its low value")
    ax.barh(ys + 0.2, [s[2] for s in sens], height=0.4, color="tab:orange", label="parameter at its high value")
    ax.set_yticks(ys, [s[0] for s in sens])
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel(f"change of {col} from the baseline ({rows[0][col]:.4g})")
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _heatmap(path, rows, names, col):
    plt = _plt()
    a, b = names
    xs, ys = sorted({r[a] for r in rows}), sorted({r[b] for r in rows})
    z = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        z[ys.index(r[b]), xs.index(r[a])] = r[col]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(z, origin="lower", aspect="auto")
    ax.set_xticks(range(len(xs)), [_label(v) for v in xs])
    ax.set_yticks(range(len(ys)), [_label(v) for v in ys])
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


def _label(v) -> str:
    return f"{v:g}" if isinstance(v, (int, float)) else str(v)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    _plt().close(fig)
    return path
