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


BIG = 1e8   # a band edge beyond this is no limit (a one-sided band: "at least ...")


def kind_of(value, paper, band) -> str:
    """What a metric's paper value is: "check" (a pass / fail: paper 1, band [1, 1]), "spec" (a
    limit the paper specifies: the band's upper edge is the paper value and its lower edge 0 or
    below, or its lower edge is the paper value and it has no upper one), "paper" (a value to
    reproduce, with a ratio), or "band" / "reported" (no paper value: a band of ours, or none)."""
    if not isinstance(paper, (int, float)) or isinstance(paper, bool):
        return "reported" if band is None else "band"
    if band is not None and paper == 1 and list(band) == [1, 1]:
        return "check"
    if band is not None and ((band[1] == paper and band[0] <= 0) or (band[0] == paper and band[1] >= BIG)):
        return "spec"
    return "paper"


def _reference(kind: str, paper, band, value) -> tuple[str, str]:
    """(the paper column, the ratio column) of a metric of ``kind``."""
    numeric = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if kind == "paper":
        ratio = value / paper if numeric and paper != 0 else None
        return f"{paper:g}", "-" if ratio is None else f"{ratio:.3f}"
    if kind == "spec":
        upper = band[1] == paper
        margin = ((paper - value) if upper else (value - paper)) / abs(paper) * 100 if numeric and paper else None
        return (f"\u2264 {paper:g} (spec)" if upper else f"\u2265 {paper:g} (spec)",
                "-" if margin is None else f"margin {margin:.0f} %")
    if kind == "check":
        return "pass / fail", "-"
    return "-", "-"


def metric_rows(summary: dict) -> list[dict]:
    """One row per metric: its kind (kind_of), paper (a value, a specification or a pass / fail),
    ours, ratio (to a paper value) or margin (to a specification), band, check ('ok', 'FAIL' or
    None: not checked)."""
    rows = []
    paper, tol = summary.get("paper") or {}, summary.get("tolerance") or {}
    for k, v in (summary.get("metrics") or {}).items():
        p, band = paper.get(k), tol.get(k)
        kind = kind_of(v, p, band)
        ref, ratio = _reference(kind, p, band, v)
        check = None if band is None else ("ok" if v is not None and band[0] <= v <= band[1] else "FAIL")
        ours = ("pass" if v == 1 else "fail") if kind == "check" else fmt(v)
        rows.append({"experiment": summary["experiment"], "metric": k, "value": v, "ours": ours, "kind": kind,
                     "paper": ref, "ratio": ratio,
                     "band": "-" if band is None else f"[{band[0]:.4g}, {band[1]:.4g}]", "check": check})
    return rows


def note_text(v) -> str:
    """A note as the page shows it: text as it is, numbers to 4 significant digits, a mapping as
    "key: value; ...", a list comma-separated (never a JSON dump)."""
    if isinstance(v, str):
        return v
    if isinstance(v, dict):
        return "; ".join(f"{k}: {note_text(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return ", ".join(note_text(x) for x in v)
    return fmt(v)


def _experiment(folder: Path) -> dict:
    s = json.loads((folder / "summary.json").read_text())
    rows = metric_rows(s)
    checked = [r for r in rows if r["check"]]
    notes = dict(s.get("notes") or {})
    warns = notes.pop("warnings", [])
    notes = {k: note_text(v) for k, v in notes.items()}
    return {"name": s["experiment"], "summary": s, "rows": rows, "checked": checked,
            "passed": sum(r["check"] == "ok" for r in checked), "notes": notes, "warnings": warns,
            "plots": [f"{folder.name}/{p.name}" for p in sorted(folder.glob("*.png"))],
            "alts": {f"{folder.name}/{p.name}": _alt(s["experiment"], p) for p in sorted(folder.glob("*.png"))},
            "files": [f"{folder.name}/{f}" for f in ("results.csv", "summary.json") if (folder / f).exists()],
            "step": _step_text(s.get("step_s")), "wall": s.get("wall_time_s"),
            "simulated": None if s.get("simulated_time_s") is None else fmt(s["simulated_time_s"])}


def _alt(name: str, png: Path) -> str:
    """An image's alt text: the experiment, the file and the paper values / specifications the
    figure draws (its PNG Description, experiments/common.py save_figure)."""
    from ..experiments.common import figure_description
    text = figure_description(png)
    return f"{name}: {png.name}" + (f"; {text}" if text else "")


def _step_text(step) -> str:
    if isinstance(step, dict):
        return ", ".join(f"{k} {v:g} s" for k, v in step.items())
    return "-" if step is None else f"{step:g} s"


def experiments(out: Path) -> list[dict]:
    """The experiments of an output folder in the registry's order (each paper's in the paper's
    order, as `hydroleg list` lists them), others after them by name."""
    from ..experiments import REGISTRY
    order = {n: i for i, n in enumerate(REGISTRY)}
    found = [_experiment(p.parent) for p in Path(out).glob("*/summary.json")]
    return sorted(found, key=lambda e: (order.get(e["name"], len(order)), e["name"]))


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
