"""The study metrics (ssp/metrics.py) against signals whose answers are known in closed form,
their command-line names, and their use by `hydroleg simulate --metric` and the sweeps."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from hydroleg.ssp import metrics
from hydroleg.ssp.metrics import parse, sine_response, step_response, tracking

TAU, T0 = 0.02, 0.1


def first_order(dt=1e-5, stop=0.6, ref=1000.0, start=0.0):
    t = np.arange(0.0, stop, dt)
    y = np.where(t >= T0, start + (ref - start) * (1 - np.exp(-(t - T0) / TAU)), start)
    return t, y


def test_first_order_step_has_the_textbook_rise_and_settling_times():
    """y = ref (1 - e^(-(t - t0)/tau)): 10-90 % rise tau ln 9, 2 % settling tau ln 50, no overshoot."""
    t, y = first_order()
    m = step_response(t, y, T0, 1000.0, band=0.02, tail_s=0.01)
    assert m["rise_time_s"] == pytest.approx(TAU * math.log(9), rel=1e-6)
    assert m["settling_time_s"] == pytest.approx(TAU * math.log(50), abs=2e-5)   # one sample
    assert m["overshoot_pct"] == 0.0
    assert m["steady_state_error_pct"] == pytest.approx(-100 * math.exp(-(0.6 - 0.005 - T0) / TAU), rel=0.05)


def test_a_step_between_two_levels_and_downwards():
    t, y = first_order(start=200.0, ref=-300.0)
    m = step_response(t, y, T0, -300.0, start=200.0)
    assert m["rise_time_s"] == pytest.approx(TAU * math.log(9), rel=1e-6) and m["overshoot_pct"] == 0.0


def test_second_order_overshoot_is_exp_of_minus_zeta_pi_over_sqrt():
    zeta, wn = 0.3, 200.0
    t = np.arange(0.0, 0.5, 1e-6)
    wd = wn * math.sqrt(1 - zeta ** 2)
    s = np.clip(t - T0, 0.0, None)
    y = 1 - np.exp(-zeta * wn * s) * (np.cos(wd * s) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * s))
    m = step_response(t, y, T0, 1.0)
    assert m["overshoot_pct"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), rel=1e-6)
    # settling into 2 %: the last time the envelope-bounded response leaves the band, within one cycle
    assert 0.0 < m["settling_time_s"] <= 4.2 / (zeta * wn)


def test_settling_is_inf_when_the_response_is_outside_the_band_at_the_end():
    t = np.linspace(0, 1, 1001)
    assert step_response(t, np.where(t > 0.1, 0.5, 0.0), 0.1, 1.0)["settling_time_s"] == math.inf


def test_tracking_and_sine_response_of_known_signals():
    t = np.linspace(0.0, 2.0, 20001)
    ref = np.sin(2 * math.pi * 3 * t)
    y = 2.0 * np.sin(2 * math.pi * 3 * t - math.radians(30.0)) + 0.1   # twice the amplitude, 30 deg behind
    s = sine_response(t, y, ref, 3.0)
    assert s["amplitude_ratio"] == pytest.approx(2.0, rel=1e-9) and s["phase_lag_deg"] == pytest.approx(30.0, abs=1e-7)
    e = tracking(ref + 0.5 * np.cos(t), ref)
    assert e["max_error"] == pytest.approx(0.5) and e["rms_error"] == pytest.approx(
        0.5 * math.sqrt(np.mean(np.cos(t) ** 2)), rel=1e-12)


def test_command_line_names():
    m = parse("step:hdu.F_out@0.01=1000,band=0.05")
    assert (m.kind, m.signal, m.t_step, m.ref, m.band) == ("step", "hdu.F_out", 0.01, 1000.0, 0.05)
    assert m.keys == [f"hdu.F_out.{k}" for k in metrics.STEP_KEYS]
    assert parse("track:hdu.F_out~reference.y").keys == ["hdu.F_out~reference.y.rms_error",
                                                          "hdu.F_out~reference.y.max_error"]
    assert parse("sine:leg.q_hip~ref_hip.y@1.5").freq == 1.5
    assert metrics.signals_of(["hdu.p1", "track:hdu.F_out~reference.y"]) == ["hdu.p1", "hdu.F_out", "reference.y"]
    for bad in ("step:hdu.F_out", "track:hdu.F_out", "sine:a~b", "rise:hdu.F_out@1=2", "step:a@x=1", "step:a@1=2,tol=3"):
        with pytest.raises(ValueError, match="expected step:SIGNAL"):
            parse(bad)


def test_simulate_metric_equals_the_experiments_step_figures(tmp_path):
    """`hydroleg simulate hdu-step --metric step:...` prints and stores the figures the hdu-step
    experiment reports (one implementation: experiments.common.step_metrics)."""
    from hydroleg.ssp import packing
    from hydroleg.ssp.experiments.common import step_metrics
    from hydroleg.ssp.master import simulate_ssp
    out = tmp_path / "r.csv"
    p = subprocess.run([sys.executable, "-m", "hydroleg.ssp.cli", "simulate", "hdu-step", "--out", str(out),
                        "--metric", "step:hdu.F_out@0.01=1000", "--metric", "track:hdu.F_out~reference.y"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    got = json.loads(out.with_suffix(".json").read_text())["metrics"]
    r = simulate_ssp(str(packing.ssp_path("hdu-step")))
    exp = step_metrics(r.time, r["hdu.F_out"], 0.01, 1000.0)
    assert got["hdu.F_out.rise_time_s"] * 1e3 == pytest.approx(exp["rise_time_ms"], rel=1e-12)
    assert got["hdu.F_out.overshoot_pct"] == pytest.approx(exp["overshoot_pct"], rel=1e-12)
    assert got["hdu.F_out~reference.y.max_error"] == pytest.approx(1000.0)   # at the step
    assert "hdu.F_out.settling_time_s = " in p.stdout
    bad = subprocess.run([sys.executable, "-m", "hydroleg.ssp.cli", "simulate", "hdu-step", "--metric",
                          "step:hdu.Fout@0.01=1000"], capture_output=True, text=True)
    assert bad.returncode == 2 and "did you mean hdu.F_out" in bad.stderr


def test_a_sweep_reports_a_step_metric_per_case_and_plots_it_with_units(tmp_path):
    from hydroleg.ssp.sweeps import sweep
    res = sweep("hdu-step", vary={"controller.Kp": [0.6, 0.8], "controller.Ki": [1.0, 1.2]},
                outputs=["step:hdu.F_out@0.01=1000"], out=tmp_path, workers=1)
    rise = {(r["controller.Kp"], r["controller.Ki"]): r["hdu.F_out.rise_time_s"] for r in res.rows}
    assert all(0.005 < x < 0.03 for x in rise.values())
    assert all(rise[(0.8, ki)] < rise[(0.6, ki)] for ki in (1.0, 1.2))   # more gain, faster
    assert (tmp_path / "hdu.F_out.overshoot_pct.heatmap.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="expected step:SIGNAL"):
        sweep("hdu-step", vary={"controller.Kp": [0.6]}, outputs=["step:hdu.F_out"], out=tmp_path / "x", workers=1)
