"""The report (issue 16): OUT/index.html of a real output folder rendered by headless Chromium,
every checked metric on it with its value, nothing on the network; `hydroleg run`'s terminal
output short, without Python warnings or the machine's paths."""
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import lxml.html
import pytest

from helpers import ROOT

EXE = str(Path(sys.executable).parent / "hydroleg")
# the last one warns: the adaptive master with Jacobi passes accepts steps as stalled where the
# compensator passes the controller's jumps on within a step (with its default Gauss-Seidel passes
# it does not)
RUNS = (["hdu-step"], ["leg-step"], ["hdu-compensation", "--master", "adaptive", "--coupling", "jacobi"])
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    work = tmp_path_factory.mktemp("report")
    done = {}
    for args in RUNS:
        p = subprocess.run([EXE, "run", *args, "--out", "out"], cwd=work, capture_output=True, text=True,
                           timeout=900)
        assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
        done[args[0]] = p
    return work / "out", done


def _summaries(out: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(out.glob("*/summary.json"))]


def _checked(summary: dict):
    for k, band in summary["tolerance"].items():
        if band is not None:
            yield k, summary["metrics"][k]


def test_run_prints_one_line_per_experiment_the_checked_table_and_no_warnings_or_paths(runs):
    out, done = runs
    for name, p in done.items():
        text = p.stdout + p.stderr
        assert "RuntimeWarning" not in text and "Warning:" not in text, text
        for path in {str(ROOT), sys.prefix, str(Path(sys.prefix).resolve()), str(out.parent)}:
            assert path not in text, f"{path} printed by `hydroleg run {name}`"
        summary = json.loads((out / name / "summary.json").read_text())
        n_checked = len(list(_checked(summary)))
        lines = p.stdout.splitlines()
        assert lines[0].startswith(name) and f"{n_checked}/{n_checked} checks ok" in lines[0]
        assert len(lines) <= n_checked + 10, p.stdout        # checked metrics only, no full table
        assert "every metric: out/summary.md" in p.stdout and "report:       out/index.html" in p.stdout
    warned = done["hdu-compensation"].stdout
    assert sum("warning(s), in summary.json" in line for line in warned.splitlines()) == 1
    notes = json.loads((out / "hdu-compensation" / "summary.json").read_text())["notes"]
    assert notes["warnings"] and all(w.startswith("RuntimeWarning: adaptive master:") for w in notes["warnings"])


def test_the_page_holds_every_checked_metric_with_its_value(runs):
    out, _ = runs
    page = lxml.html.parse(str(out / "index.html")).getroot()
    for s in _summaries(out):
        for k, v in _checked(s):
            rows = page.xpath(f'//table[@class="checked"]//tr[@data-experiment="{s["experiment"]}"][@data-metric="{k}"]')
            assert len(rows) == 1, (s["experiment"], k)
            shown = rows[0].xpath('td[contains(@class, "ours")]')[0].text_content().strip()
            if rows[0].get("data-kind") == "check":     # a pass / fail statement, as such
                assert shown == ("pass" if v == 1 else "fail"), (s["experiment"], k, shown, v)
                continue
            assert shown == "never" if v is None else math.isclose(float(shown), v, rel_tol=1e-3, abs_tol=1e-12), \
                (s["experiment"], k, shown, v)
        assert page.get_element_by_id(f"exp-{s['experiment']}") is not None
    for title in ("Paper 000", "Paper 001", "Paper 002", "Co-simulation accuracy and speed"):
        assert title in page.text_content()
    md = (out / "summary.md").read_text()
    assert all(f"| {s['experiment']} | {k} |" in md for s in _summaries(out) for k in s["metrics"])


def test_paper_values_specifications_and_pass_fail_checks_are_told_apart(runs):
    """A specification (leg-step's rise time <= 0.3 s) gets its limit and a margin, not a ratio; a
    value to reproduce (hdu-step's 9.63 ms) its ratio; the experiments come in the registry's order;
    the checked table scrolls rather than clips."""
    from hydroleg.ssp.report import kind_of, note_text
    assert kind_of(0.058, 0.3, [0.0, 0.3]) == "spec" and kind_of(9.7, 9.63, [8.0, 11.0]) == "paper"
    assert kind_of(1, 1, [1, 1]) == "check" and kind_of(2.0, 1.5, [1.5, 1e9]) == "spec"
    assert kind_of(0.5, None, [0, 1]) == "band" and kind_of(0.5, None, None) == "reported"
    assert note_text({"a": 1.23456789, "b": [1, "x"]}) == "a: 1.235; b: 1, x"
    out, _ = runs
    page = lxml.html.parse(str(out / "index.html")).getroot()
    row = page.xpath('//table[@class="checked"]//tr[@data-experiment="leg-step"][@data-metric="pid_hip_rise_time_s"]')[0]
    cells = [td.text_content().strip() for td in row.xpath("td")]
    assert cells[2] == "\u2264 0.3 (spec)" and cells[4].startswith("margin ") and row.get("data-kind") == "spec"
    row = page.xpath('//table[@class="checked"]//tr[@data-experiment="hdu-step"][@data-metric="rise_time_ms"]')[0]
    assert row.get("data-kind") == "paper" and float(row.xpath("td")[4].text_content()) > 0.5
    order = [h.get("id") for h in page.xpath('//div[@class="exp"]')]
    assert order.index("exp-hdu-step") < order.index("exp-hdu-compensation")      # the registry's order
    assert page.xpath('//div[@class="scroll"]//table[@class="checked"]')
    assert "{" not in " ".join(li.text_content() for li in page.xpath('//div[@class="exp"]//ul[@class="small"]/li'))


def test_the_page_references_nothing_on_the_network_and_every_local_file_exists(runs):
    out, _ = runs
    text = (out / "index.html").read_text()
    page = lxml.html.fromstring(text)
    refs = [v for el in page.iter() for a, v in el.attrib.items() if a in ("src", "href")]
    assert refs and "@import" not in text and "url(" not in text
    for ref in refs:
        assert not ref.startswith(("http:", "https:", "//", "/", "file:")), ref
        if not ref.startswith("#"):
            assert (out / ref).is_file(), ref
    images = page.xpath("//img/@src")
    assert len(images) == len(list(out.glob("*/*.png"))) > 0


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_chromium_renders_the_page_with_every_image_loaded(runs, tmp_path):
    out, _ = runs
    probe = out / "probe.html"     # the page plus a script that marks what loaded, next to it
    probe.write_text((out / "index.html").read_text().replace("</body>", """<script>
window.addEventListener("load", () => {
  const broken = [...document.images].filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src);
  document.body.setAttribute("data-images", document.images.length);
  document.body.setAttribute("data-broken", broken.length ? broken.join(" ") : "none");
});
</script></body>"""))
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run", "--virtual-time-budget=10000"]
    dom = subprocess.run([*flags, f"--user-data-dir={tmp_path / 'p1'}", "--dump-dom", probe.as_uri()],
                         capture_output=True, text=True, timeout=180)
    body = lxml.html.fromstring(dom.stdout).xpath("//body")[0]
    assert body.get("data-broken") == "none", body.get("data-broken")
    assert int(body.get("data-images")) == len(list(out.glob("*/*.png")))
    probe.unlink()
    shot = tmp_path / "page.png"
    subprocess.run([*flags, f"--user-data-dir={tmp_path / 'p2'}", f"--screenshot={shot}", "--window-size=1400,3000",
                    (out / "index.html").as_uri()], capture_output=True, text=True, timeout=180)
    from PIL import Image
    img = Image.open(shot).convert("RGB")
    assert img.size == (1400, 3000)
    assert len(img.getcolors(maxcolors=1 << 20) or []) > 50, "the screenshot is blank"


def test_report_command_rewrites_the_page_from_an_output_folder(runs, tmp_path):
    out, _ = runs
    (out / "index.html").unlink()
    p = subprocess.run([EXE, "report", str(out)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and (out / "index.html").is_file(), p.stderr
    empty = tmp_path / "empty"
    empty.mkdir()
    p = subprocess.run([EXE, "report", str(empty)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "summary.json" in p.stderr


def test_bench_after_run_rewrites_the_page_with_the_speed_section(runs, tmp_path, monkeypatch):
    """`make run` then `make bench` (bench.json written after the page): the page holds the speed
    section without a `hydroleg report` by hand."""
    from hydroleg.ssp import bench, cli
    out, _ = runs
    work = tmp_path / "out"
    shutil.copytree(out, work)
    assert "No <code>bench.json</code>" in (work / "index.html").read_text()

    def fake_bench(folder):
        (folder / "bench.json").write_text(json.dumps({"hdu_realtime_factor": 512.0}))
        return 0
    monkeypatch.setattr(bench, "main", fake_bench)
    monkeypatch.setattr(cli, "_ensure_built", lambda: None)
    assert cli.main(["bench", "--out", str(work)]) == 0
    page = (work / "index.html").read_text()
    assert "No <code>bench.json</code>" not in page and "hdu_realtime_factor" in page and "512" in page


def test_every_paper_value_and_specification_is_drawn_on_a_figure_of_its_experiment(runs):
    """Issue 27, item 1: each checked metric with a paper value to reproduce or a specification
    (report.kind_of "paper" / "spec") is listed in the PNG Description (experiments/common.py
    save_figure) of at least one of its experiment's figures, and the page's alt text carries it."""
    from hydroleg.ssp.experiments.common import figure_description
    from hydroleg.ssp.report import kind_of
    out, _ = runs
    page = lxml.html.parse(str(out / "index.html")).getroot()
    alts = {img.get("src"): img.get("alt") for img in page.xpath("//img")}
    drawn = set()
    for s in _summaries(out):
        name = s["experiment"]
        texts = [figure_description(p) for p in sorted((out / name).glob("*.png"))]
        assert all(t.startswith("paper: ") for t in texts), (name, texts)
        for p in sorted((out / name).glob("*.png")):
            assert figure_description(p) in alts[f"{name}/{p.name}"], (name, p.name)
        items = {kv.strip() for t in texts for kv in t[len("paper: "):].split(";")}
        for k, _v in _checked(s):
            if kind_of(s["metrics"][k], s["paper"].get(k), s["tolerance"][k]) in ("paper", "spec"):
                assert f"{k}={s['paper'][k]:g}" in items, (name, k, texts)
                drawn.add((name, k))
    assert ("hdu-step", "overshoot_pct") in drawn and ("leg-step", "fl_knee_settling_time_s") in drawn
