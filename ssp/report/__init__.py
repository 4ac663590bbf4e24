"""The results report of an output folder: OUT/index.html (one self-contained page, Jinja2
templates in templates/, the plots referenced relatively) and OUT/summary.md (every metric).

    hydroleg report OUT          # `hydroleg run` writes both after its experiments
"""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

from ..experiments.results_md import PAPERS

HERE = Path(__file__).resolve().parent
TEMPLATES = HERE / "templates"


def fmt(v) -> str:
    """A metric's value as the page, summary.md and the terminal print it."""
    if v is None:
        return "never"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, (int, float)):
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    return str(v)


def metric_rows(summary: dict) -> list[dict]:
    """One row per metric: paper, ours, ratio, band, check ('ok', 'FAIL' or None: not checked)."""
    rows = []
    paper, tol = summary.get("paper") or {}, summary.get("tolerance") or {}
    for k, v in (summary.get("metrics") or {}).items():
        p, band = paper.get(k), tol.get(k)
        ratio = v / p if isinstance(p, (int, float)) and p != 0 and isinstance(v, (int, float)) else None
        check = None if band is None else ("ok" if v is not None and band[0] <= v <= band[1] else "FAIL")
        rows.append({"experiment": summary["experiment"], "metric": k, "value": v, "ours": fmt(v),
                     "paper": "-" if p is None else f"{p:g}", "ratio": "-" if ratio is None else f"{ratio:.3f}",
                     "band": "-" if band is None else f"[{band[0]:.4g}, {band[1]:.4g}]", "check": check})
    return rows


def _experiment(folder: Path) -> dict:
    s = json.loads((folder / "summary.json").read_text())
    rows = metric_rows(s)
    checked = [r for r in rows if r["check"]]
    notes = dict(s.get("notes") or {})
    warns = notes.pop("warnings", [])
    notes = {k: v if isinstance(v, str) else json.dumps(v) for k, v in notes.items()}
    return {"name": s["experiment"], "summary": s, "rows": rows, "checked": checked,
            "passed": sum(r["check"] == "ok" for r in checked), "notes": notes, "warnings": warns,
            "plots": [f"{folder.name}/{p.name}" for p in sorted(folder.glob("*.png"))],
            "files": [f"{folder.name}/{f}" for f in ("results.csv", "summary.json") if (folder / f).exists()],
            "step": _step_text(s.get("step_s")), "wall": s.get("wall_time_s"),
            "simulated": s.get("simulated_time_s")}


def _step_text(step) -> str:
    if isinstance(step, dict):
        return ", ".join(f"{k} {v:g} s" for k, v in step.items())
    return "-" if step is None else f"{step:g} s"


def experiments(out: Path) -> list[dict]:
    return [_experiment(p.parent) for p in sorted(Path(out).glob("*/summary.json"))]


def papers() -> list[dict]:
    return tomllib.loads((HERE / "papers.toml").read_text())["paper"]


def groups(exps: list[dict]) -> list[dict]:
    """The papers in order 000, 001, 002, then the co-simulation study, each with its
    experiments (grouped by results_md.PAPERS' prefixes); the rest under "Other"."""
    prefixes = {title.split(":")[0]: p for title, p in PAPERS}
    out, seen = [], set()
    for paper in papers():
        mine = [e for e in exps if e["name"].startswith(prefixes[paper["group"]])]
        seen |= {e["name"] for e in mine}
        out.append({**paper, "experiments": mine})
    rest = [e for e in exps if e["name"] not in seen]
    if rest:
        out.append({"group": "Other", "anchor": "other", "title": "Other experiments", "claim": "",
                    "assumptions": [], "sources": [], "experiments": rest})
    return out


def _bench(out: Path) -> list[tuple[str, str]] | None:
    path = Path(out) / "bench.json"
    if not path.is_file():
        return None
    flat = []
    for k, v in json.loads(path.read_text()).items():
        items = v.items() if isinstance(v, dict) else [(None, v)]
        flat += [(k if sub is None else f"{k}.{sub}", fmt(x)) for sub, x in items
                 if x is None or isinstance(x, (int, float, str))]
    return flat


def context(out: Path) -> dict:
    exps = experiments(out)
    grouped = groups(exps)
    checked = [r for g in grouped for e in g["experiments"] for r in e["checked"]]   # in the page's order
    return {"experiments": exps, "groups": grouped, "checked": checked,
            "passed": sum(r["check"] == "ok" for r in checked), "bench": _bench(out),
            "warned": [e for e in exps if e["warnings"]]}


def _environment():
    import jinja2
    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)), autoescape=True,
                              undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)


def write_report(out: Path) -> Path:
    """OUT/index.html from every OUT/*/summary.json (and OUT/bench.json when present)."""
    out = Path(out)
    html = _environment().get_template("index.html.j2").render(**context(out))
    path = out / "index.html"
    path.write_text(html)
    return path


def summary_md(out: Path) -> str:
    lines = ["# Every metric", "", "Written by `hydroleg run` (and `hydroleg report`); the checked figures "
             "and the plots: index.html.", ""]
    for g in groups(experiments(out)):
        if not g["experiments"]:
            continue
        lines += [f"## {g['title']}", "", "| experiment | metric | paper | ours | ratio | band | check |",
                  "|---|---|---|---|---|---|---|"]
        lines += [f"| {r['experiment']} | {r['metric']} | {r['paper']} | {r['ours']} | {r['ratio']} | "
                  f"{r['band']} | {r['check'] or '-'} |" for e in g["experiments"] for r in e["rows"]]
        lines.append("")
    return "\n".join(lines)


def write_summary_md(out: Path) -> Path:
    path = Path(out) / "summary.md"
    path.write_text(summary_md(out))
    return path


def write_all(out: Path) -> tuple[Path, Path]:
    return write_summary_md(out), write_report(out)
