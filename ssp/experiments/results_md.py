"""Write the checked figures of a `hydroleg run all` output folder into docs/results.md
(`make run` does, after the run): one table per paper, between the markers below, the
rest of the page (the discussion) left as it is.

    python -m hydroleg.ssp.experiments.results_md OUT_DIR docs/results.md
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

BEGIN, END = "<!-- written by make run: begin -->", "<!-- written by make run: end -->"
PAPERS = (("Paper 002: the HDU under variable load stiffness and damping", ("hdu-",)),
          ("Paper 001: the HyQ leg, PID vs LQR vs feedback linearisation", ("leg-",)),
          ("Paper 000: hip force control in swing and support", ("imc-", "support-")),
          ("Co-simulation accuracy (ours)", ("cosim-",)),
          ("Studies run as Dask sweeps (ours)", ("sweep-",)))


def _fmt(v) -> str:
    return "never" if v is None else f"{v:.4g}"


def _rows(summary: dict) -> list[str]:
    rows = []
    for k, band in summary.get("tolerance", {}).items():
        if band is None:
            continue
        v, p = summary["metrics"].get(k), summary.get("paper", {}).get(k)
        ok = v is not None and band[0] <= v <= band[1]
        ratio = f"{v / p:.3f}" if p not in (None, 0) and v is not None else "-"
        rows.append(f"| {summary['experiment']} | {k} | {'-' if p is None else f'{p:g}'} | {_fmt(v)} | "
                    f"{ratio} | [{band[0]:.4g}, {band[1]:.4g}] | {'ok' if ok else 'FAIL'} |")
    return rows


def _trust_rows(summary: dict) -> list[str]:
    """One row per experiment: its power bonds' worst residual and the warnings (docs/energy.md)."""
    e, plaus = summary.get("energy") or {}, summary.get("plausibility") or []
    bonds = e.get("bonds") or {}
    if not bonds and not plaus and not e.get("studied", {}).get("runs"):
        worst = "no power bond (HDU and load in one FMU)" if summary["experiment"].startswith("hdu-") else "-"
    elif bonds:
        key = max(bonds, key=lambda k: bonds[k]["residual_rel_system"])
        b = bonds[key]
        worst = (f"{100 * b['residual_rel_system']:.2g} % ({key}, {b['residual_J']:.2g} J; "
                 f"{100 * b['residual_rel']:.2g} % of its own)")
    else:
        worst = "-"
    checked = [p for p in plaus if not p.get("studied")]
    above = e.get("above_tolerance") or []
    st = e.get("studied") or {}
    studied = (f"{st.get('runs', 0)} runs, worst {100 * st.get('worst_rel_system', 0):.2g} %, "
               f"{len(plaus) - len(checked)} plausibility" if st.get("runs") else "-")
    return [f"| {summary['experiment']} | {e.get('runs', 0)} | {worst} | "
            f"{', '.join(above) or 'none'} | {len(checked)} | {studied} |"]


def tables(out: Path) -> str:
    summaries = [json.loads(p.read_text()) for p in sorted(Path(out).glob("*/summary.json"))]
    parts = [BEGIN, "", "Every checked metric of the last `make run` (paper value, ours, ratio, the band it "
             "must lie in); the runs are deterministic.", ""]
    for title, prefixes in PAPERS:
        rows = [r for s in summaries if s["experiment"].startswith(prefixes) for r in _rows(s)]
        if rows:
            parts += [f"### {title}", "", "| experiment | metric | paper | ours | ratio | band | check |",
                      "|---|---|---|---|---|---|---|", *rows, ""]
    trust = [r for s in summaries for r in _trust_rows(s)]
    if trust:
        parts += ["### Trust checks: power-bond energy residuals and plausibility (docs/energy.md)", "",
                  "Per experiment, over its checked runs: the largest energy residual of a power bond (of the "
                  "energy transferred; tolerance 1 %), the bonds above the tolerance, the components' "
                  "plausibility warnings; and the runs its study makes off the design on purpose.", "",
                  "| experiment | runs | largest residual | above 1 % | plausibility warnings | studied runs |",
                  "|---|---|---|---|---|---|", *trust, ""]
    return "\n".join(parts + [END])


def update(out: Path, page: Path) -> None:
    text = page.read_text()
    block = tables(out)
    if BEGIN in text and END in text:
        text = text[:text.index(BEGIN)] + block + text[text.index(END) + len(END):]
    else:   # first time: after the title paragraph
        head, _, rest = text.partition("\n## ")
        text = head.rstrip() + "\n\n## Checked figures\n\n" + block + "\n\n## " + rest
    page.write_text(text)


if __name__ == "__main__":
    update(Path(sys.argv[1]), Path(sys.argv[2]))
    print(f"wrote the checked figures of {sys.argv[1]} into {sys.argv[2]}")
