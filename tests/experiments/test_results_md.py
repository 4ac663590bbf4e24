"""docs/results.md's generated tables: every checked metric, per paper, the discussion kept."""
import json

from hydroleg.ssp.experiments import results_md


def _summary(tmp_path, name, metrics, paper, tolerance):
    d = tmp_path / "out" / name
    d.mkdir(parents=True)
    (d / "summary.json").write_text(json.dumps({"experiment": name, "metrics": metrics, "paper": paper,
                                                "tolerance": tolerance}))


def test_tables_hold_the_checked_metrics_by_paper_and_the_prose_stays(tmp_path):
    _summary(tmp_path, "hdu-step", {"rise_time_ms": 9.742, "note_only": 1.0},
             {"rise_time_ms": 9.63, "note_only": None}, {"rise_time_ms": [8.186, 11.07], "note_only": None})
    _summary(tmp_path, "leg-step", {"hip_overshoot_pct": 12.0}, {"hip_overshoot_pct": None},
             {"hip_overshoot_pct": [0.0, 10.0]})
    page = tmp_path / "results.md"
    page.write_text("# Results\n\nintro\n\n## Discussion\n\nkept text\n")
    results_md.update(tmp_path / "out", page)
    first = page.read_text()
    assert "| hdu-step | rise_time_ms | 9.63 | 9.742 | 1.012 | [8.186, 11.07] | ok |" in first
    assert "| leg-step | hip_overshoot_pct | - | 12 | - | [0, 10] | FAIL |" in first
    assert "note_only" not in first                           # unchecked metrics are not listed
    assert first.index("Paper 002") < first.index("Paper 001") and "kept text" in first and "intro" in first
    results_md.update(tmp_path / "out", page)                # a second run replaces, never appends
    assert page.read_text() == first
