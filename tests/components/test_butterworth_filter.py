"""ButterworthFilter through FMI against scipy.signal.butter + lfilter, its -3 dB point,
the numerical derivative, and bad input."""
import math

import numpy as np
import pytest
from scipy import signal

from helpers import table_defaults

P = table_defaults("ButterworthFilter")
FMI_ERROR = 3


def drive(fmu, x1, x2, h, outs=("y1", "y2", "dy1", "dy2")):
    rows = []
    for a, b in zip(x1, x2):
        fmu.set("x1", a)
        fmu.set("x2", b)
        assert fmu.step(h) == 0, fmu.log
        rows.append(fmu.get(*outs))
    return np.array(rows)


def reference(x, fc, Ts):
    """scipy's 3rd-order Butterworth, started at rest at the first sample."""
    b, a = signal.butter(3, fc, fs=1.0 / Ts)
    y, _ = signal.lfilter(b, a, x, zi=signal.lfilter_zi(b, a) * x[0])
    return y


@pytest.mark.parametrize("fc,Ts", [(30.0, 1e-3), (5.0, 1e-3), (200.0, 1e-3), (30.0, 2e-4)])
def test_filter_equals_scipy_butter_lfilter(raw_fmu, fc, Ts):
    f = raw_fmu("ButterworthFilter", {"fc": fc, "Ts": Ts})
    rng = np.random.default_rng(17)
    n = 600
    x1 = 0.3 + np.cumsum(rng.normal(0, 0.01, n)) + rng.normal(0, 0.005, n)   # rough angle-like signal
    x2 = 2e6 + rng.normal(0, 1e4, n)                                          # pressure-like, large offset
    out = drive(f, x1, x2, Ts)
    for col, x in ((0, x1), (1, x2)):
        y = reference(x, fc, Ts)
        assert np.max(np.abs(out[:, col] - y)) < 1e-9 * np.max(np.abs(y))
    # the derivative is the difference quotient of the filtered signal (0 at the first sample)
    y1 = out[:, 0]
    assert out[0, 2] == 0.0
    np.testing.assert_allclose(out[1:, 2], np.diff(y1) / Ts, rtol=1e-9, atol=1e-9 * np.max(np.abs(out[:, 2])))


def test_constant_input_has_no_start_up_transient(raw_fmu):
    f = raw_fmu("ButterworthFilter")
    out = drive(f, np.full(50, 0.7), np.full(50, -1234.5), P["Ts"])
    np.testing.assert_allclose(out[:, 0], 0.7, rtol=1e-14)
    np.testing.assert_allclose(out[:, 1], -1234.5, rtol=1e-14)
    assert np.max(np.abs(out[:, 2:] )) < 1e-8


def test_minus_3_dB_at_the_cut_off(raw_fmu):
    Ts, fc = P["Ts"], P["fc"]
    assert fc == 30.0 and Ts == 1e-3
    f = raw_fmu("ButterworthFilter")
    t = np.arange(2000) * Ts
    out = drive(f, np.sin(2 * np.pi * fc * t), np.sin(2 * np.pi * 3.0 * t), Ts)
    last = slice(1000, 2000)                       # 1 s: 30 and 3 whole periods after the transient
    M = np.column_stack([np.sin(2 * np.pi * fc * t), np.cos(2 * np.pi * fc * t)])[last]
    amp30 = np.hypot(*np.linalg.lstsq(M, out[last, 0], rcond=None)[0])
    assert 20 * np.log10(amp30) == pytest.approx(-3.0103, abs=1e-3)
    M3 = np.column_stack([np.sin(2 * np.pi * 3.0 * t), np.cos(2 * np.pi * 3.0 * t)])[last]
    amp3 = np.hypot(*np.linalg.lstsq(M3, out[last, 1], rcond=None)[0])
    assert amp3 == pytest.approx(1.0, abs=1e-5)    # flat pass band


@pytest.mark.parametrize("T_der", [0.0, 5e-3])
def test_derivative_of_a_ramp_is_the_slope(raw_fmu, T_der):
    Ts = P["Ts"]
    f = raw_fmu("ButterworthFilter", {"T_der": T_der})
    t = np.arange(400) * Ts
    out = drive(f, 0.1 + 2.5 * t, -0.7 * t, Ts)
    np.testing.assert_allclose(out[-100:, 2], 2.5, rtol=1e-9)
    np.testing.assert_allclose(out[-100:, 3], -0.7, rtol=1e-9)


def test_output_held_between_samples(raw_fmu):
    f = raw_fmu("ButterworthFilter")
    outs = []
    for k in range(40):
        f.set("x1", math.sin(0.3 * k))
        assert f.step(2.5e-4) == 0
        outs.append(f.get("y1"))
    outs = np.array(outs).reshape(10, 4)
    assert np.all(outs == outs[:, :1]) and len(np.unique(outs[:, 0])) == 10


@pytest.mark.parametrize("params", [{"fc": 500.0}, {"fc": 800.0}, {"fc": 60.0, "Ts": 0.01}])
def test_cut_off_at_or_above_nyquist_is_fmi2Error_naming_fc(raw_fmu, params):
    f = raw_fmu("ButterworthFilter", params)
    assert f.status == FMI_ERROR
    msgs = [m for s, m in f.log if s == FMI_ERROR]
    assert msgs and "fc" in msgs[-1] and "Nyquist" in msgs[-1], f.log
    assert f.step(1e-3) == FMI_ERROR


@pytest.mark.parametrize("name,value,rng", [("Ts", 0.0, "[1e-09, 1]"), ("Ts", -1e-3, "[1e-09, 1]"),
                                            ("fc", 0.0, "(0, inf)"), ("T_der", -1.0, "[0, inf)")])
def test_bad_parameter_is_fmi2Error_naming_it(raw_fmu, name, value, rng):
    f = raw_fmu("ButterworthFilter", init=False)
    assert f.set(name, value) == FMI_ERROR
    msg = [m for s, m in f.log if s == FMI_ERROR][-1]
    assert name in msg and rng in msg
    assert f.inst.exit_initialization_mode() == FMI_ERROR


@pytest.mark.parametrize("inp", ["x1", "x2"])
def test_nan_input_is_fmi2Error_naming_it(raw_fmu, inp):
    f = raw_fmu("ButterworthFilter")
    assert f.step(1e-3) == 0
    f.set(inp, math.nan)
    assert f.step(1e-3) == FMI_ERROR
    msg = [m for s, m in f.log if s == FMI_ERROR][-1]
    assert f"input {inp}" in msg and "not finite" in msg
