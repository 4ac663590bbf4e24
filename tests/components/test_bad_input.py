"""Bad input: fmi2Error with a log line naming the variable and its range; nothing crashes."""
import math
import subprocess
import sys

import pytest

from hydroleg.fmus import build
from hydroleg.ssp import packing

FMI_ERROR = 3

BAD_PARAMETERS = [
    ("VariableLoadHDU", "Vg1", 0.0, "(0, inf)"),
    ("VariableLoadHDU", "Vg2", -1e-7, "(0, inf)"),
    ("VariableLoadHDU", "Ap", -3e-4, "(0, inf)"),
    ("VariableLoadHDU", "m_t", 0.0, "(0, inf)"),
    ("VariableLoadHDU", "beta_e", -8e8, "(0, inf)"),
    ("VariableLoadHDU", "K0", -1e6, "[0, inf)"),
    ("VariableLoadHDU", "M", -1.0, "[0, inf)"),
    ("VariableLoad", "m_t", 0.0, "(0, inf)"),
    ("VariableLoad", "Bp0", -5e4, "[0, inf)"),
    ("VariableLoadHDU", "ps", math.nan, "(0, inf)"),
    ("ServoValve", "Kd", -1.0, "(0, inf)"),
    ("ForceController", "Ts", 0.0, "[1e-09, 1]"),
    ("LoadCompensator", "Bp", 0.0, "(0, inf)"),
    ("LoadCompensator", "K", -5.0, "[0, inf)"),
]


@pytest.mark.parametrize("model,name,value,rng", BAD_PARAMETERS)
def test_out_of_range_parameter_is_fmi2Error_naming_variable_and_range(raw_fmu, model, name, value, rng):
    f = raw_fmu(model, init=False)
    assert f.set(name, value) == FMI_ERROR
    msgs = [m for s, m in f.log if s == FMI_ERROR]
    assert msgs and name in msgs[-1] and rng in msgs[-1], f.log
    # the instance is alive and keeps answering with fmi2Error (not Fatal, no crash)
    assert f.inst.exit_initialization_mode() == FMI_ERROR
    assert f.step(1e-3) == FMI_ERROR


@pytest.mark.parametrize("model,params,needle", [
    ("VariableLoadHDU", {"ps": 0.4e6, "p0": 0.5e6}, "ps"),
    ("ServoValve", {"ps": 1e6, "p0": 1e6}, "ps"),
    ("VariableLoadHDU", {"L0": 0.06}, "L0"),
    ("VariableLoad", {"L0": 0.06}, "L0"),
    ("VariableLoadHDU", {"ps_sim": 0.5e6, "emulated_load": True}, "ps_sim"),
    ("VariableLoadHDU", {"L0_sim": 0.06}, "L0_sim"),
    ("ForceController", {"u_min": 0.0, "u_max": 0.0}, "u_max"),
])
def test_inconsistent_parameters_fail_at_initialisation(raw_fmu, model, params, needle):
    f = raw_fmu(model, params)
    assert f.status == FMI_ERROR
    assert any(needle in m for s, m in f.log if s == FMI_ERROR), f.log


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("model,inp", [("VariableLoadHDU", "u"), ("ForceController", "F_meas"),
                                       ("LoadCompensator", "F_meas"), ("ServoValve", "pA"),
                                       ("VariableLoad", "F_piston")])
def test_non_finite_input_is_fmi2Error_naming_the_input(raw_fmu, model, inp, value):
    f = raw_fmu(model)
    assert f.step(1e-3) == 0
    assert f.set(inp, value) == 0
    assert f.step(1e-3) == FMI_ERROR
    msg = [m for s, m in f.log if s == FMI_ERROR][-1]
    assert f"input {inp}" in msg and "not finite" in msg


def test_a_good_instance_is_not_affected_by_a_bad_one(raw_fmu):
    bad = raw_fmu("VariableLoadHDU", {"Ap": -1.0}, instance="bad")
    good = raw_fmu("VariableLoadHDU", instance="good")
    assert bad.status == FMI_ERROR and good.status == 0
    assert good.step(1e-3) == 0


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "hydroleg.ssp.cli", *args], capture_output=True, text=True, timeout=300)


def test_master_stops_and_prints_the_fmu_line(tmp_path):
    """A system parameter out of range: the FMU it is bound to (hdu.beta_e) refuses it, the master prints its line."""
    out = tmp_path / "r.csv"
    p = _cli("simulate", str(packing.ssp_path("hdu-step")), "--stop", "0.05", "--step", "1e-3",
             "--param", "beta_eff=-8e8", "--out", str(out))
    assert p.returncode != 0
    assert "beta_e" in p.stderr and "(0, inf)" in p.stderr and "hdu" in p.stderr, p.stderr


def test_the_log_line_is_the_failing_fmus_own(tmp_path):
    """Ten FMUs, the second one fails: its line, not another's, is in the message (fmpy's logger
    proxy keeps one logger per process, the last one added; the master routes each message by
    the instance name it carries)."""
    from hydroleg.ssp.archive import open_ssp
    from hydroleg.ssp.master import CosimError, Simulation
    from hydroleg.ssp.reader import read_ssd
    with open_ssp(packing.ssp_path("leg-position")) as folder:
        sim = Simulation(read_ssd(folder), parameters={"valve_hip.T_line": 1e-4, "cyl_hip.T_line": 1e-4})
        with pytest.raises(CosimError) as e:
            sim.run(0.01, 2.5e-4, master="jacobi")
    assert e.value.component == "valve_hip"
    assert any("exceeds the line delay T_line = 0.0001 s" in m for m in e.value.log), e.value.log
    assert "exceeds the line delay" in str(e.value) and "valve_hip" in str(e.value)


def test_master_reports_an_infinite_value_on_a_connection(tmp_path):
    """Finite parameters whose sum overflows: the reference output becomes inf at t = 0.02 s.
    The rows recorded before the stop go to r.partial.csv; an earlier r.csv is left as it was."""
    out = tmp_path / "r.csv"
    out.write_text("earlier run\n")
    p = _cli("simulate", str(packing.ssp_path("hdu-step")), "--stop", "0.1", "--step", "1e-3",
             "--param", "reference.step_height=1e308", "--param", "reference.ramp_height=1e308",
             "--param", "reference.ramp_start=0", "--param", "reference.ramp_duration=0.01",
             "--param", "reference.step_time=0.02", "--out", str(out))
    assert p.returncode != 0
    assert "reference.y" in p.stderr and "0.02" in p.stderr, p.stderr
    rows = (tmp_path / "r.partial.csv").read_text().splitlines()
    assert rows[0].startswith("time,") and 5 < len(rows) < 30   # what was recorded before the stop
    assert out.read_text() == "earlier run\n"


def test_solver_divergence_is_fmi2Error(raw_fmu):
    """An end stop so stiff that the state overflows: the core reports it instead of returning inf."""
    f = raw_fmu("VariableLoadHDU", {"L0": 0.0, "k_endstop": 1e300})
    st = 0
    for _ in range(50):
        f.set("u", -10.0)
        st = f.step(1e-3)
        if st:
            break
    assert st == FMI_ERROR
    msg = [m for s, m in f.log if s == FMI_ERROR][-1]
    assert "diverged" in msg and "x_piston" in msg


def test_master_stops_when_a_solver_diverges(tmp_path):
    """Retract into an end stop that is far too stiff: the HDU core diverges, the master names it."""
    out = tmp_path / "r.csv"
    p = _cli("simulate", str(packing.ssp_path("hdu-step")), "--stop", "0.5", "--step", "1e-3",
             "--param", "hdu.L0=0", "--param", "hdu.k_endstop=1e300",
             "--param", "reference.step_height=-1000", "--out", str(out))
    assert p.returncode == 1
    assert "hdu" in p.stderr and "fmi2DoStep" in p.stderr and "diverged" in p.stderr, p.stderr
    assert len((tmp_path / "r.partial.csv").read_text().splitlines()) > 2 and not out.exists()


def test_hostile_fmu_inside_an_archive_is_refused_before_extraction(tmp_path):
    """An SSP whose FMU carries a zip-slip entry: refused, nothing written outside the temp folder."""
    import zipfile
    from hydroleg.ssp.master import CosimError, simulate_ssp
    evil_fmu = tmp_path / "evil.fmu"
    with zipfile.ZipFile(evil_fmu, "w") as z:
        with zipfile.ZipFile(build.FMU_DIR / "SignalSource.fmu") as good:
            for n in good.namelist():
                z.writestr(n, good.read(n))
        z.writestr("../../hydroleg_escaped.txt", "x")
    ssp = tmp_path / "evil.ssp"
    with zipfile.ZipFile(packing.ssp_path("hdu-step")) as src, zipfile.ZipFile(ssp, "w") as dst:
        for n in src.namelist():
            dst.writestr(n, evil_fmu.read_bytes() if n == "resources/SignalSource.fmu" else src.read(n))
    with pytest.raises(CosimError, match=r"reference.*hydroleg_escaped.*'\.\.' path component"):
        simulate_ssp(str(ssp), 0.01, 1e-3)
    assert not (tmp_path.parent / "hydroleg_escaped.txt").exists()
    assert not any(p.name == "hydroleg_escaped.txt" for p in tmp_path.parent.parent.glob("*"))
