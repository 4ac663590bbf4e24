"""The experiments reproduce paper 002 within the documented tolerances (README, "Results")."""
import json

import pytest

from ssp.experiments import DEFAULT_MASTER, DEFAULT_STEP, EXPERIMENTS

KEYS = {"experiment", "metrics", "paper", "master", "step_s", "wall_time_s", "simulated_time_s"}


@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_experiment_metrics_within_tolerance(tmp_path, name):
    o = EXPERIMENTS[name](tmp_path / name, master=DEFAULT_MASTER[name], step=DEFAULT_STEP[name])
    path = o.write(tmp_path / name)
    assert o.failures() == []
    summary = json.loads(path.read_text())
    assert KEYS <= set(summary)
    assert summary["experiment"] == name and summary["master"] == DEFAULT_MASTER[name]
    # a time series; a frequency sweep (leg-phase) has one row per frequency, a parameter
    # study (leg-fl-robustness) one row per case
    assert (tmp_path / name / "results.csv").read_text().split(",", 1)[0] in ("time", "frequency_hz", "case")
    assert list((tmp_path / name).glob("*.png"))
    assert all(v == v for v in summary["metrics"].values())   # no NaN metric


def test_step_metrics_on_a_known_curve():
    """The metric code itself: an exact first-order response has rise time tau ln 9, no overshoot."""
    import numpy as np
    from ssp.experiments.common import nrmse_pct, step_metrics
    t = np.linspace(0, 0.2, 20001)
    tau = 0.004
    y = np.where(t >= 0.01, 1000 * (1 - np.exp(-(t - 0.01) / tau)), 0.0)
    m = step_metrics(t, y, 0.01, 1000.0)
    assert m["rise_time_ms"] == pytest.approx(tau * np.log(9) * 1e3, rel=1e-4)
    assert m["overshoot_pct"] == 0.0 and abs(m["steady_state_error_pct"]) < 1e-6
    assert nrmse_pct(y + 10.0, y) == pytest.approx(1.0, rel=1e-6)
