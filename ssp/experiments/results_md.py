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


def tables(out: Path) -> str:
    summaries = [json.loads(p.read_text()) for p in sorted(Path(out).glob("*/summary.json"))]
    parts = [BEGIN, "", "Every checked metric of the last `make run` (paper value, ours, ratio, the band it "
             "must lie in); the runs are deterministic.", ""]
    for title, prefixes in PAPERS:
        rows = [r for s in summaries if s["experiment"].startswith(prefixes) for r in _rows(s)]
        if rows:
            parts += [f"### {title}", "", "| experiment | metric | paper | ours | ratio | band | check |",
                      "|---|---|---|---|---|---|---|", *rows, ""]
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
