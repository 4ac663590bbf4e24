"""Issue 25: a user's own variant of a shipped system is right by default, or refused with a
message that says what to do.  Each test is one of the traps the issue lists (each failed before
the change): two defaults for one system, one quantity in several parameters, a misspelt name
in a sweep, a diverging case recorded `ok`, error messages without the right name, a failed
run overwriting an earlier result."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from hydroleg.ssp import packing
from hydroleg.ssp.archive import open_ssp
from hydroleg.ssp.cli import main
from hydroleg.ssp.master import Simulation, simulate_ssp
from hydroleg.ssp.reader import SSPError, read_ssd
from hydroleg.ssp.experiments.common import step_metrics
from hydroleg.ssp.sweeps import sweep


def _sim(name: str) -> tuple:
    ctx = open_ssp(packing.ssp_path(name))
    return ctx, Simulation(read_ssd(ctx.__enter__()))


# --------------------------------------------------------------- one default per system
def test_simulate_and_run_use_the_systems_one_default(tmp_path, capsys):
    """`simulate hdu-step` ran Jacobi (9.67 % overshoot), `run hdu-step` Gauss-Seidel (4.54 %):
    now both run the system's default and print it first."""
    assert main(["simulate", "hdu-step", "--out", str(tmp_path / "s.csv")]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("hdu-step: master gauss-seidel, step 0.001 s, 0 .. 0.3 s, pythonfmu FMUs"), first
    assert main(["run", "hdu-step", "--out", str(tmp_path / "run")]) == 0
    assert "(master gauss-seidel, step 0.001 s, pythonfmu FMUs)" in capsys.readouterr().out.splitlines()[0]
    summary = json.loads((tmp_path / "run" / "hdu-step" / "summary.json").read_text())
    side = json.loads((tmp_path / "s.json").read_text())
    assert (summary["master"], summary["step_s"], summary["fmus"]) == ("gauss-seidel", 1e-3, "pythonfmu")
    assert (side["master"], side["step_s"], side["fmus"], side["defaults"], side["status"]) == \
        ("gauss-seidel", 1e-3, "pythonfmu", "system", "ok")
    r = simulate_ssp(str(packing.ssp_path("hdu-step")))
    m = step_metrics(r.time, r["hdu.F_out"], 0.01, 1000.0)
    assert m["overshoot_pct"] == pytest.approx(summary["metrics"]["overshoot_pct"], rel=1e-12)
    assert r.meta["master"] == "gauss-seidel" and r.meta["step_s"] == 1e-3


def test_every_experiment_runs_at_its_systems_default():
    """The experiments' master and step are read from their system's SSD (one place)."""
    from hydroleg.ssp.experiments import REGISTRY
    for e in REGISTRY.values():
        if e.system is not None:
            d = packing.defaults(e.system)
            assert (e.master, e.step) == (d.master, d.step), e.name
            assert d.annotated
    for name in packing.names():
        d = packing.defaults(name)
        assert d.annotated and d.master == "gauss-seidel" and d.step in (1e-3, 2.5e-4, 1.25e-4) and d.stop > 0


def test_an_archive_without_our_annotation_gets_the_documented_fallback(tmp_path):
    """Someone else's SSP: master gauss-seidel (reader.FALLBACK_MASTER); its step must be given."""
    folder = tmp_path / "foreign"
    with open_ssp(packing.ssp_path("hdu-step")) as f:
        shutil.copytree(f, folder)
    ssd = folder / "SystemStructure.ssd"
    text = ssd.read_text()
    start = text.index("    <ssd:Annotations>\n      <ssc:Annotation type=\"org.hydroleg.default-experiment\">")
    end = text.index("    </ssd:Annotations>\n", start) + len("    </ssd:Annotations>\n")
    ssd.write_text(text[:start] + text[end:])
    sim = Simulation(read_ssd(folder))
    assert not sim.system.defaults.annotated and sim.system.defaults.master == "gauss-seidel"
    with pytest.raises(ValueError, match="no default step: give --step"):
        sim.settings()
    run = sim.settings(step=1e-3)
    assert (run.master, run.stop, run.step) == ("gauss-seidel", 0.3, 1e-3)
    assert "hydroleg's defaults for an archive without ours" in run.describe("pythonfmu")


# --------------------------------------------------------------- one parameter for one quantity
def test_the_supply_pressure_is_one_system_parameter():
    ctx, sim = _sim("leg-position")
    try:
        assert set(sim.system.parameters) == {"ps", "p0", "beta_eff"}
        bound = sim.system.bound_to("ps")
        assert sorted(bound) == sorted([("valve_hip", "ps"), ("valve_knee", "ps"), ("cyl_hip", "ps"), ("cyl_knee", "ps")])
        sim.set_parameters({"ps": 12e6})
        assert all(sim.parameter_values[c][v] == 12e6 for c, v in bound)
        with pytest.raises(SSPError, match=r"valve_hip\.ps = 12000000.0 contradicts the system parameter ps = "
                                           r"16000000.0.*set ps=12000000.0 instead"):
            sim.set_parameters({"valve_hip.ps": 12e6})
        sim.set_parameters({"ps": 12e6, "cyl_hip.ps": 12e6})   # the same value: fine
        with pytest.raises(SSPError, match="did you mean ps"):
            sim.set_parameters({"pss": 12e6})
    finally:
        ctx.__exit__(None, None, None)


def test_the_fl_controllers_model_of_the_supply_is_its_own():
    """FeedbackLinearisation's ps, p0, beta_eff are its model of the plant (the robustness study
    varies them): not bound to the system's."""
    ctx, sim = _sim("leg-position-fl")
    try:
        assert ("fl", "ps") not in sim.system.bound_to("ps")
        sim.set_parameters({"ps": 14e6, "fl.ps": 16e6})
    finally:
        ctx.__exit__(None, None, None)


def _archive_with_supply(tmp_path, ps: float):
    src = tmp_path / "sources"
    shutil.copytree(packing.SOURCES / "hdu-step", src / "hdu-step")
    ssv = src / "hdu-step" / "system.ssv"
    ssv.write_text(ssv.read_text().replace('name="ps"><ssv:Real value="7000000.0"', f'name="ps"><ssv:Real value="{ps!r}"'))
    return packing.pack("hdu-step", packing.fmu_dir("pythonfmu"), tmp_path / "out", sources=src)


def test_libcosim_applies_the_system_parameter_too(tmp_path):
    """An archive whose system set says ps = 5 MPa: libcosim (which applies only each component's
    first binding) runs it as we do, and not as the 7 MPa system."""
    pytest.importorskip("libcosimpy")
    from hydroleg.ssp.interop import nrmse_by_column, output_columns
    from hydroleg.ssp.recorder import read_csv
    path = _archive_with_supply(tmp_path, 5e6)
    out = tmp_path / "lc.csv"
    p = subprocess.run([sys.executable, "-m", "hydroleg.ssp.interop", "libcosim", str(path), "--stop", "0.3",
                        "--step", "0.001", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    theirs = read_csv(out)
    ours = simulate_ssp(str(path), 0.3, 1e-3, master="jacobi")
    seven = simulate_ssp(str(packing.ssp_path("hdu-step")), 0.3, 1e-3, master="jacobi")
    err = nrmse_by_column(theirs, ours, output_columns(path))
    assert max(err.values()) <= 1e-6, err
    assert max(nrmse_by_column(theirs, seven, output_columns(path)).values()) > 1.0


def test_an_archive_whose_copy_contradicts_its_system_parameter_is_refused(tmp_path):
    folder = tmp_path / "x"
    with open_ssp(packing.ssp_path("hdu-step")) as f:
        shutil.copytree(f, folder)
    ssv = folder / "resources" / "system.ssv"
    ssv.write_text(ssv.read_text().replace('value="7000000.0"', 'value="5000000.0"'))
    with pytest.raises(SSPError, match=r"hdu\.ps = 7000000.0 contradicts the system parameter ps = 5000000.0"):
        read_ssd(folder)


# --------------------------------------------------------------- check before running
def test_a_misspelt_sweep_name_is_refused_before_the_first_case(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", "hdu-step", "--vary", "hdu.Ps=5e6,7e6", "--output", "hdu.F_out", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "has no parameter 'Ps'; did you mean hdu.ps?" in err and "Its parameters:" in err
    assert not out.exists()
    assert main(["sweep", "hdu-step", "--vary", "ps=5e6,7e6", "--output", "hdu.F_ot", "--out", str(out)]) == 2
    assert "unknown output 'hdu.F_ot'" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("param,message", [
    ("hdu.Ps=5e6", "component 'hdu' (VariableLoadHDU) has no parameter 'Ps'; did you mean hdu.ps?"),
    ("hdu.F_out=1", "hdu.F_out: an output of 'hdu'"),
    ("hdu.u=1", "hdu.u: an input of 'hdu'"),
    ("hdu.Ap_eff=1", "has no parameter 'Ap_eff'"),
    ("hdux.ps=1", "unknown component 'hdux'; did you mean hdu?"),
])
def test_unknown_names_say_what_exists(param, message, capsys):
    assert main(["simulate", "hdu-step", "--stop", "0.01", "--param", param]) == 2
    assert message in capsys.readouterr().err


def test_a_calculated_parameter_says_what_to_set():
    ctx, sim = _sim("leg-position")
    try:
        with pytest.raises(SSPError, match=r"cyl_hip\.Ap: a calculated parameter \(Piston .*set the parameters"):
            sim.set_parameters({"cyl_hip.Ap": 1e-4})
    finally:
        ctx.__exit__(None, None, None)


def test_an_unknown_system_name_lists_the_systems(capsys):
    assert main(["simulate", "hdu-stpe"]) == 2
    err = capsys.readouterr().err
    assert "unknown system 'hdu-stpe'" in err and "did you mean hdu-step" in err and "leg-position" in err


def test_a_failed_experiment_leaves_the_earlier_results(tmp_path, capsys):
    assert main(["run", "hdu-step", "--out", str(tmp_path)]) == 0
    before = (tmp_path / "hdu-step" / "summary.json").read_text()
    assert main(["run", "hdu-step", "--out", str(tmp_path), "--master", "iterative", "--rtol", "0", "--atol", "0"]) == 2
    assert (tmp_path / "hdu-step" / "summary.json").read_text() == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# --------------------------------------------------------------- a diverged result is not ok
def test_the_diverging_sweep_case_is_not_ok(tmp_path):
    """ps x Kp on hdu-step: 21 MPa with Kp 1.6 oscillates with a growing amplitude (the loop is
    unstable): 'diverged', with the reason; the stable cases stay 'ok'."""
    r = sweep("hdu-step", vary={"ps": [7e6, 21e6], "controller.Kp": [0.4, 1.6]}, outputs=["hdu.F_out"],
              workers=1, out=tmp_path, progress=False, plots=False)
    status = {(row["ps"], row["controller.Kp"]): (row["status"], row["error"]) for row in r.rows}
    assert status[(21e6, 1.6)][0] == "diverged" and "growing amplitude" in status[(21e6, 1.6)][1]
    assert all(s == "ok" for k, (s, _) in status.items() if k != (21e6, 1.6)), status
    assert (r.summary["ok"], r.summary["diverged"], r.summary["master"]) == (3, 1, "gauss-seidel")


def test_simulate_strict_exits_4_on_a_diverged_run(capsys):
    assert main(["simulate", "hdu-step", "--param", "ps=21e6", "--param", "controller.Kp=1.6"]) == 0
    assert "the result DIVERGED: " in capsys.readouterr().err
    assert main(["simulate", "hdu-step", "--param", "ps=21e6", "--param", "controller.Kp=1.6", "--strict"]) == 4


def test_the_verdict_tells_a_growing_oscillation_from_settling_and_forcing():
    from hydroleg.ssp.masters.verdict import growing_oscillation
    t = np.linspace(0.0, 1.0, 1001)
    growing = np.exp(2.0 * t) * np.sin(2 * np.pi * 30 * t)
    settling = np.exp(-3.0 * t) * np.sin(2 * np.pi * 30 * t)
    forced = (1 - np.exp(-t / 0.3)) * np.sin(2 * np.pi * 30 * t)     # a sine's response from rest
    ramp = 5.0 * t
    chatter = np.exp(2.0 * t) * (-1.0) ** np.arange(len(t)) + 10.0
    t2 = np.linspace(0.0, 2.0, 2001)
    steady_sine = np.sin(2 * np.pi * 3.0 * t2)      # 0.6 periods per tenth of the run: no growth by phase
    limit_cycle = (1 - 0.02 * np.exp(-t / 0.2)) * np.sin(2 * np.pi * 30 * t)   # saturated: below 5 %
    assert growing_oscillation(growing)[0] == "diverged"
    assert growing_oscillation(settling)[0] == ""
    assert growing_oscillation(ramp)[0] == ""
    assert growing_oscillation(forced, growth=1.0)[0] == ""
    assert growing_oscillation(chatter)[0] == "chatter"
    assert growing_oscillation(steady_sine)[0] == "" and growing_oscillation(steady_sine, growth=1.0)[0] == ""
    assert growing_oscillation(limit_cycle)[0] == ""
