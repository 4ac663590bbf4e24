"""The experiments reproduce paper 002 within the documented tolerances (README, "Results")."""
import json

import pytest

from hydroleg.ssp.experiments import DEFAULT_MASTER, EXPERIMENTS, REGISTRY, RunContext

KEYS = {"experiment", "metrics", "paper", "master", "step_s", "wall_time_s", "simulated_time_s"}


@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_experiment_metrics_within_tolerance(tmp_path, name):
    o = REGISTRY[name](RunContext(tmp_path / name))     # at its defaults
    path = o.write(tmp_path / name)
    assert o.failures() == []
    summary = json.loads(path.read_text())
    assert KEYS <= set(summary)
    assert summary["experiment"] == name and summary["master"] == DEFAULT_MASTER[name]
    # a time series; a frequency sweep (leg-phase) has one row per frequency, a parameter
    # study (leg-fl-robustness) one row per case
    assert (tmp_path / name / "results.csv").read_text().split(",", 1)[0] in ("time", "frequency_hz", "case", "epsilon")
    assert list((tmp_path / name).glob("*.png"))
    assert all(v == v for v in summary["metrics"].values())   # no NaN metric
    # `hydroleg run NAME --fmus native`: the native FMUs give the same metrics, bit for bit
    n = REGISTRY[name](RunContext(tmp_path / "native" / name, build="native"))
    native = json.loads(n.write(tmp_path / "native" / name).read_text())
    assert native["metrics"] == summary["metrics"]


def test_step_metrics_on_a_known_curve():
    """The metric code itself: an exact first-order response has rise time tau ln 9, no overshoot."""
    import numpy as np
    from hydroleg.ssp.experiments.common import nrmse_pct, step_metrics
    t = np.linspace(0, 0.2, 20001)
    tau = 0.004
    y = np.where(t >= 0.01, 1000 * (1 - np.exp(-(t - 0.01) / tau)), 0.0)
    m = step_metrics(t, y, 0.01, 1000.0)
    assert m["rise_time_ms"] == pytest.approx(tau * np.log(9) * 1e3, rel=1e-4)
    assert m["overshoot_pct"] == 0.0 and abs(m["steady_state_error_pct"]) < 1e-6
    assert nrmse_pct(y + 10.0, y) == pytest.approx(1.0, rel=1e-6)


def test_cosim_accuracy_pieces():
    """The study's bookkeeping: a run that raises is recorded, not fatal; stability is
    'every swept step up to h'; grids without the reference samples are interpolated."""
    import math
    import numpy as np
    from hydroleg.ssp.experiments import cosim_accuracy as ca

    ref = {"time": np.arange(0.0, 0.3005, 1e-3)}
    ctx = RunContext()
    r = ca.run_one(ctx, "hdu", "no-such-master", 1e-3, ref)
    assert r.status == "error" and not r.stable and math.isnan(r.nrmse) and "no-such-master" in r.message

    import time
    # a budget shorter than the setup: stopped at the first recorded row (the C hot loop
    # runs the whole leg study step in well under the former 0.3 s budget)
    r = ca.run_one(ctx, "leg", "jacobi", 6.25e-5, ref, deadline=time.perf_counter() + 2e-3)
    assert r.status == "timeout" and "budget" in r.message and r.wall_time_s < 1.5
    r = ca.run_one(ctx, "hdu", "jacobi", 1e-3, ref, deadline=time.perf_counter() - 1.0)
    assert r.status == "skipped"

    def rec(h, status):
        return ca.RunRecord("hdu", "m", h, status, 1.0, {}, {}, False, 0.0)
    assert ca.max_stable_step([rec(1e-4, "ok"), rec(1e-3, "ok"), rec(5e-4, "error")]) == 1e-4
    assert ca.max_stable_step([rec(1e-4, "ok"), rec(5e-4, "ok"), rec(1e-3, "inaccurate")]) == 5e-4
    assert ca.max_stable_step([rec(1e-4, "inaccurate"), rec(1e-3, "ok")]) is None
    assert ca.step_key(6.25e-5) == "62p5us" and ca.step_key(1e-3) == "1000us"

    class R:
        time = np.arange(0.0, 0.30001, 2e-3)
        cols = {"y": 3.0 * np.arange(0.0, 0.30001, 2e-3)}

        def __getitem__(self, k):
            return self.cols[k]
    y, interpolated = ca.sample(R(), "y", ref["time"])
    assert interpolated and np.allclose(y, 3.0 * ref["time"])
    R.time = np.arange(0.0, 0.30001, 5e-4)
    R.cols = {"y": 3.0 * R.time}
    y, interpolated = ca.sample(R(), "y", ref["time"])
    assert not interpolated and np.allclose(y, 3.0 * ref["time"], atol=1e-12)
