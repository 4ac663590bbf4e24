"""The win64 and aarch64-linux binaries of the native FMUs agree with linux64.

The host is cross-compiled (mingw / aarch64-linux-gnu-gcc) and runs every
FMU's binary of that platform in one process: under wine for win64, under
qemu-user for aarch64.  Agreement: 1e-9 of each output's magnitude over the
run (other C math libraries, so not bit for bit in general); a balance residual
(LegMechanics' E_balance) of the magnitude of the energy it balances.
"""
import numpy as np
import pytest

import native_helpers as nh

LINUX = "x86_64-linux"
TOL = 1e-9


@pytest.fixture(scope="module", autouse=True)
def native_fmus():
    return nh.ensure_native_fmus()


def _run(platform):
    why = nh.runner(platform).missing
    if why:
        pytest.skip(f"{platform}: {why}")
    r, outs = nh.host_run_all(platform)
    assert r.returncode == 0, r.stdout + r.stderr
    return outs


@pytest.mark.parametrize("platform", ["x86_64-windows", "aarch64-linux"])
def test_cross_platform_binaries_agree_with_linux(platform):
    outs = _run(platform)
    linux = nh.host_run_all(LINUX)[1]
    worst = {m: nh.rel_diff(outs[m], linux[m], m) for m in nh.MODELS}
    print(f"\n{platform} vs x86_64-linux, largest relative difference per model: "
          + ", ".join(f"{m} {d:.1e}" for m, d in worst.items()))
    for m in nh.MODELS:
        assert outs[m].shape == linux[m].shape, m
        assert np.isfinite(outs[m]).all(), m
    bad = {m: d for m, d in worst.items() if not d <= TOL}
    assert not bad, bad


def test_bad_input_under_wine_is_fmi2Error_too():
    if nh.runner("x86_64-windows").missing:
        pytest.skip(f"x86_64-windows: {nh.runner('x86_64-windows').missing}")
    status, logs = nh.bad_run("x86_64-windows", "ServoValve", "Kd", -1.0, "pA")
    assert status["set_bad_param"] == 3 and status["step_nan_input"] == 3 and status["step_before_init"] == 3
    assert any("parameter Kd = -1" in m and "(0, inf)" in m for m in logs), logs
    assert any("input pA = nan" in m for m in logs), logs
