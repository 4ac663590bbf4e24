"""Interoperability: validators, independent instances and versions, reset, other SSP engines."""
import os
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from lxml import etree

from hydroleg.fmus import build
from hydroleg.ssp import packing
from hydroleg.ssp.interop import nrmse_by_column, output_columns, run_fmpy_ssp
from hydroleg.ssp.master import simulate_ssp
from hydroleg.ssp.recorder import read_csv

MODELS = [next(d.glob("*.toml")).stem for d in build.component_dirs()]
from helpers import FMPY_SYSTEMS, LEG_SYSTEMS, STEP, STOP  # noqa: E402

# libcosim: every system, every output within 1 %. fmpy.ssp: the HDU systems
# within 1 %; it starts every connector at 0 instead of the connected outputs
# (no initial exchange), which the leg systems, started in equilibrium with
# stiff transmission lines, feel as a violent start transient: for them
# fmpy.ssp is checked to run with the bindings applied (see the test).
ENGINE_SYSTEMS = sorted(STOP)


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_finds_no_problem(model):
    assert validate_fmu(str(build.FMU_DIR / f"{model}.fmu")) == []


def test_two_instances_side_by_side_stay_independent(raw_fmu):
    soft = raw_fmu("VariableLoadHDU", {"variable_load": False, "K0": 5e5}, instance="soft")
    stiff = raw_fmu("VariableLoadHDU", {"variable_load": False, "K0": 2e6}, instance="stiff")
    for _ in range(200):
        for f in (soft, stiff):
            f.set("u", 0.3)
            assert f.step(1e-3) == 0
    alone = raw_fmu("VariableLoadHDU", {"variable_load": False, "K0": 5e5}, instance="alone")
    alone.run({"u": 0.3}, 0.2, 1e-3)
    assert soft.get("F_out") == alone.get("F_out")        # bit for bit: nothing shared
    assert soft.get("x_piston") > 1.5 * stiff.get("x_piston")


def test_fmus_of_different_versions_run_their_own_code(tmp_path, raw_fmu):
    """A SignalSource built from patched C (its output + 1000) beside ours, in one process."""
    comp = tmp_path / "signal_source"
    shutil.copytree(next(d for d in build.component_dirs() if d.name == "signal_source"), comp)
    c = comp / "signal_source.c"
    c.write_text(c.read_text().replace("    y[Y_y] = value(c, c->st.t);\n    return HL_OK;\n}\n\nint hl_step",
                                       "    y[Y_y] = value(c, c->st.t) + 1000.0;\n    return HL_OK;\n}\n\nint hl_step")
                 .replace("    y[Y_y] = value(c, c->st.t);\n    return HL_OK;\n}\n",
                          "    y[Y_y] = value(c, c->st.t) + 1000.0;\n    return HL_OK;\n}\n"))
    variant = build.build_fmu(comp, tmp_path / "fmus")
    with zipfile.ZipFile(variant) as z, zipfile.ZipFile(build.FMU_DIR / "SignalSource.fmu") as z0:
        mods = {n for n in z.namelist() if n.startswith("resources/SignalSource_")}
        mods0 = {n for n in z0.namelist() if n.startswith("resources/SignalSource_")}
        assert mods and mods0 and not (mods & mods0)      # version-unique module and core names
    ours = raw_fmu("SignalSource", instance="ours")
    import conftest
    orig = conftest.build.FMU_DIR
    try:
        conftest.build.FMU_DIR = tmp_path / "fmus"
        theirs = raw_fmu("SignalSource", instance="theirs")
    finally:
        conftest.build.FMU_DIR = orig
    for f in (ours, theirs):
        assert f.step(1e-3) == 0
    assert ours.get("y") == 0.0 and theirs.get("y") == 1000.0
    again = raw_fmu("SignalSource", instance="ours-again")   # loaded after the variant: still ours
    assert again.step(1e-3) == 0 and again.get("y") == 0.0


def test_reset_returns_to_start_values(raw_fmu):
    f = raw_fmu("VariableLoadHDU", {"K0": 2e6})
    first = f.run({"u": 0.5}, 0.05, 1e-3, record=("F_out", "p1"))
    assert f.inst.reset() == 0
    assert f.get("K0") == pytest.approx(1e6)                  # the table's start value again
    assert f.inst.enter_initialization_mode(0.0) == 0         # fmi2SetupExperiment + fmi2EnterInitializationMode
    assert f.set("K0", 2e6) == 0
    assert f.inst.exit_initialization_mode() == 0
    f.t = 0.0
    second = f.run({"u": 0.5}, 0.05, 1e-3, record=("F_out", "p1"))
    assert np.array_equal(first, second)


def test_reset_clears_an_error(raw_fmu):
    f = raw_fmu("VariableLoadHDU", {"Ap": -1.0})
    assert f.status == 3
    assert f.inst.reset() == 0
    assert f.inst.enter_initialization_mode(0.0) == 0
    assert f.inst.exit_initialization_mode() == 0
    assert f.step(1e-3) == 0


@pytest.mark.parametrize("name", packing.names())
def test_packed_archive_validates(name):
    import fmpy
    from pathlib import Path
    xsd = Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    with zipfile.ZipFile(packing.ssp_path(name)) as z:
        doc = etree.fromstring(z.read("SystemStructure.ssd"))
    assert schema.validate(doc), schema.error_log


def _outputs(name):
    return output_columns(packing.ssp_path(name))


def _nrmse_by_column(other, ours, columns):
    return nrmse_by_column(other, ours, columns)


@pytest.mark.parametrize("name", FMPY_SYSTEMS)
def test_fmpy_ssp_runs_our_archives_with_bindings_passed(name):
    h = STEP.get(name, 1e-3)
    ours = simulate_ssp(str(packing.ssp_path(name)), STOP[name], h, master="jacobi")
    theirs = run_fmpy_ssp(packing.ssp_path(name), STOP[name], h)
    err = _nrmse_by_column(theirs, ours, _outputs(name))
    assert max(err.values()) <= 1.0, err
    assert theirs["reference.y"].max() > 0      # the bindings were applied


@pytest.mark.parametrize("name", LEG_SYSTEMS)
def test_fmpy_ssp_runs_the_leg_archives_from_its_zero_start(name):
    """fmpy.ssp's connectors start at 0: the first step sees zero pressures and
    piston positions and throws the joints by 3-18 deg (measured). It must
    still run, with the bindings applied: in the last 0.1 s (after the 0.1 s
    reference step) the joints follow our run to within 1.5 deg (measured
    0.1-1.1 deg; the bound references are 50 / -80 deg, the FMUs' own 0)."""
    h = STEP[name]
    ours = simulate_ssp(str(packing.ssp_path(name)), STOP[name], h, master="jacobi")
    theirs = run_fmpy_ssp(packing.ssp_path(name), STOP[name], h)
    t = theirs.time
    late = t > 0.2
    for j in ("hip", "knee"):
        q = np.degrees(theirs[f"leg.q_{j}"])
        assert np.all(np.isfinite(q))
        q_ours = np.degrees(np.interp(t, ours.time, ours[f"leg.q_{j}"]))
        assert np.max(np.abs(q[late] - q_ours[late])) < 1.5
    assert abs(np.degrees(theirs["ref_hip.y"][-1]) - 50.0) < 1e-6   # the bindings were applied


@pytest.mark.parametrize("name", ENGINE_SYSTEMS)
def test_libcosim_runs_our_archives_unchanged(tmp_path, name):
    pytest.importorskip("libcosimpy")
    out = tmp_path / "lc.csv"
    p = subprocess.run([sys.executable, "-m", "hydroleg.ssp.interop", "libcosim", str(packing.ssp_path(name)),
                        "--stop", str(STOP[name]), "--step", str(STEP.get(name, 1e-3)), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    theirs = read_csv(out)
    ours = simulate_ssp(str(packing.ssp_path(name)), STOP[name], STEP.get(name, 1e-3), master="jacobi")
    err = _nrmse_by_column(theirs, ours, _outputs(name))
    assert len(err) >= 10 and max(err.values()) <= 1.0, err
    ref = next(c for c in ("ref_hip.y", "ref_force.y", "reference.y") if c in theirs.columns)
    assert theirs[ref].max() > 0                # libcosim applied the .ssv bindings itself


def test_fmpy_logs_after_our_master_ran_in_the_same_process(tmp_path):
    """fmpy's logger proxy holds one Python logger per process: ours must not dangle there after a
    run (it did: the next fmpy.simulate_fmu crashed the process in its first log message; our
    binding's loggers are per instance now, and never touch fmpy's)."""
    script = tmp_path / "after.py"
    script.write_text(
        "import fmpy\n"
        "from hydroleg.ssp import packing\n"
        "from hydroleg.ssp.master import simulate_ssp\n"
        "simulate_ssp(str(packing.ssp_path('hdu-step')), 0.01, 1e-3, master='jacobi')\n"
        "for build in packing.BUILDS:\n"
        "    try:\n"
        "        fmpy.simulate_fmu(str(packing.fmu_dir(build) / 'ServoValve.fmu'), stop_time=0.01,\n"
        "                          start_values={'Kd': -1.0})\n"
        "    except Exception as e:\n"
        "        print('refused:', build, str(e)[:60])\n"
        "print('alive')\n")
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and "alive" in p.stdout, (p.returncode, p.stdout[-1000:], p.stderr[-1000:])
    assert p.stdout.count("refused:") == len(packing.BUILDS) and "outside its valid range" in p.stdout + p.stderr


def test_libcosim_ecco_runs_leg_position_with_its_rod_bonds(tmp_path):
    """libcosim's ECCO (ssp/interop_ecco.py) on the native leg-position archive: the two rod
    bonds registered (the TLM lines left out, as in our ECCO mode), steps between the
    communication points, the knee held (docs/masters.md, "ecco": the comparison)."""
    pytest.importorskip("libcosimpy")
    import json
    ov = {c: {"T_line": 1e-3} for c in ("valve_hip", "valve_knee", "cyl_hip", "cyl_knee")}
    csv = tmp_path / "ecco.csv"
    p = subprocess.run([sys.executable, "-m", "hydroleg.ssp.interop_ecco", str(packing.ssp_path("leg-position", "native")),
                        "--stop", "0.3", "--step", "1e-3", "--columns", "leg.q_knee", "--overrides", json.dumps(ov),
                        "--out", str(csv)], capture_output=True, text=True,
                       env={**os.environ, "OPENBLAS_NUM_THREADS": "1"}, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    info = json.loads(p.stdout.strip().splitlines()[-1])
    assert info["bonds"] == ["hip rod", "knee rod"] and info["steps"] > 300
    r = read_csv(csv)
    assert np.all(np.isfinite(r["leg.q_knee"])) and np.ptp(r["leg.q_knee"][r.time > 0.2]) < 0.01


def test_our_ecco_is_at_least_as_accurate_as_libcosims_in_no_more_steps():
    """cosim-accuracy's ECCO comparison (ssp/experiments/ecco_compare.py): on leg-position and on
    hdu-step-split, at the same settings ours needs no more steps than libcosim's and is no less
    accurate, and at libcosim's default tolerances against libcosim at its defaults in no more
    steps and no less accurate at equal work (NRMSE x steps); all within 1 % of the monolithic
    reference."""
    pytest.importorskip("libcosimpy")
    from hydroleg.ssp.experiments import RunContext, cosim_accuracy as ca, ecco_compare
    m, tol, notes = ecco_compare.compare(RunContext(), {"leg": ca.reference("leg"), "hdu": ca.reference("hdu_step_split")})
    assert "leg_ecco_libcosim" not in notes and "hdu_ecco_libcosim" not in notes, notes
    assert len(tol) == 8 and all(f"{c}_ecco_ours_libcosim_tolerances_over_libcosim_defaults_nrmse_x_steps" in tol
                                 for c in ("leg", "hdu"))
    for k, (lo, hi) in tol.items():
        assert lo <= m[k] <= hi, (k, m[k])
    for case in ("leg", "hdu"):
        for run in ("ours", "libcosim", "ours_libcosim_tolerances", "libcosim_defaults"):
            assert m[f"{case}_ecco_{run}_nrmse_pct"] <= 1.0, (case, run)
    assert m["leg_ecco_libcosim_defaults_steps"] > m["leg_ecco_libcosim_steps"]   # tighter defaults: more steps
