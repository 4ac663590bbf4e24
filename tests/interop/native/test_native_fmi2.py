"""Native FMI 2.0 FMUs (fmus/native.py) in a plain C host: bit for bit the pythonfmu FMU's numbers.

The host (tests/native/host.c) loads each binary with dlopen, without Python;
the pythonfmu FMU runs the same scenario (parameters, inputs, steps) in fmpy.
"""
import math
import shutil

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

import native_helpers as nh
from hydroleg.fmus import build

LINUX = "x86_64-linux"


@pytest.fixture(scope="module", autouse=True)
def native_fmus():
    return nh.ensure_native_fmus()


def test_host_runs_every_model_without_python():
    r, outs = nh.host_run_all(LINUX)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "LIBPYTHON absent" in r.stdout, r.stdout      # /proc/self/maps of the host
    assert sorted(outs) == sorted(nh.MODELS)


@pytest.mark.parametrize("model", nh.MODELS)
def test_linux_binary_is_bit_identical_to_the_pythonfmu_fmu(model):
    _, outs = nh.host_run_all(LINUX)
    native, py = outs[model], nh.pythonfmu_outputs(model)
    assert native.shape == py.shape == (nh.N + 1, len(nh.scenario(model).out_vrs))
    assert np.isfinite(native).all()
    assert np.ptp(native, axis=0).max() > 0        # the scenario moves something
    assert np.array_equal(native, py), f"max |diff| {np.max(np.abs(native - py))}"


@pytest.mark.parametrize("model", nh.MODELS)
def test_fmpy_validate_finds_no_problem(model):
    assert validate_fmu(str(nh.native_fmu(model, 2))) == []


def _variables(path):
    md = read_model_description(str(path))
    rows = {}
    for v in md.modelVariables:
        start = None if v.start is None else (v.start if v.type == "Boolean" else float(v.start))
        rows[v.name] = (v.valueReference, v.type, v.causality, v.variability, v.initial, start, v.unit,
                        v.min, v.max, v.description)
    units = {u.name: str(u.baseUnit) for u in md.unitDefinitions}
    outputs = [(u.variable.name, [d.name for d in u.dependencies]) for u in md.outputs]
    initial = [u.variable.name for u in md.initialUnknowns]
    return rows, units, outputs, initial


@pytest.mark.parametrize("model", nh.MODELS)
def test_same_variables_units_and_structure_as_the_pythonfmu_fmu(model):
    assert _variables(nh.native_fmu(model, 2)) == _variables(build.FMU_DIR / f"{model}.fmu")


def test_shipped_platforms_are_the_tested_ones():
    import zipfile
    want = {nh.native.platform(p).fmi2 for p in nh.runnable_platforms()}
    for m in nh.MODELS:
        with zipfile.ZipFile(nh.native_fmu(m, 2)) as z:
            folders = {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")}
        assert folders == want, m


def test_two_instances_in_two_threads_equal_one_after_the_other():
    r, outs = nh.host_run_all(LINUX)
    folder = nh._HOST_DIR / "threads"
    jobs, thread_outs = nh.host_jobs(LINUX, folder, nh.MODELS)
    t = nh.run_host(LINUX, nh.host(LINUX), "threads", str(jobs))
    assert t.returncode == 0, t.stdout + t.stderr
    for m, out in thread_outs.items():
        for k in (0, 1):
            assert np.array_equal(nh.read_outputs(out.with_name(out.name + f".t{k}")), outs[m]), (m, k)


@pytest.mark.parametrize("model,param,value,rng,inp", [
    ("VariableLoadHDU", "Vg1", 0.0, "(0, inf)", "u"),
    ("VariableLoadHDU", "ps", math.nan, "(0, inf)", "u"),
    ("ServoValve", "Kd", -1.0, "(0, inf)", "pA"),
    ("ForceController", "Ts", 0.0, "[1e-09, 1]", "F_meas"),
    ("LoadCompensator", "K", -5.0, "[0, inf)", "F_meas"),
])
def test_bad_input_is_fmi2Error_with_a_log_line_and_no_crash(model, param, value, rng, inp):
    status, logs = nh.bad_run(LINUX, model, param, value, inp)
    assert status["set_bad_param"] == 3
    assert any(f"LOG 3 bad_param {model}: parameter {param} = " in m and rng in m for m in logs), logs
    assert status["exit_after_bad_param"] == 3 and status["step_after_bad_param"] == 3
    assert status["step_ok"] == 0 and status["set_nan_input"] == 0
    assert status["step_nan_input"] == 3
    assert any(f"LOG 3 nan_input {model}: input {inp} = nan" in m and "not finite" in m for m in logs), logs
    assert status["step_again"] == 3                       # stays in the error state
    assert status["step_before_init"] == 3 and status["step_in_init_mode"] == 3
    assert any("early_step" in m and "fmi2DoStep is not allowed in the instantiated state" in m for m in logs), logs
    assert status["step_after_init"] == 0                  # a wrong-state call is refused, nothing broken
    assert status["instantiate_wrong_guid_is_null"] == 1
    assert any("wrong_guid" in m and "GUID does not match" in m for m in logs), logs


def test_instantiate_and_initialise_time():
    """Target <= 1 ms (pythonfmu FMU: ~7 ms, the first ~54 ms); printed, not asserted."""
    model = "VariableLoadHDU"
    fmu = nh.native_fmu(model, 2)
    d = nh.unpack(fmu, nh._HOST_DIR / "time" / model)
    pf, _ = nh.write_scenario(nh.scenario(model), nh._HOST_DIR / "time")
    r = nh.run_host(LINUX, nh.host(LINUX), "time", str(d / "binaries" / "linux64" / f"{model}.so"),
                    nh.token_of(fmu), str(pf), "1000")
    assert r.returncode == 0, r.stdout + r.stderr
    line = next(l for l in r.stdout.splitlines() if l.startswith("TIME"))
    print(f"\n{model} native FMI 2 instantiate + initialise (all {len(nh.table(model).parameters)} "
          f"parameters set): {line}")


def test_an_importer_rebuilds_the_binary_from_sources(tmp_path):
    """`make` in sources/ gives a binary that computes the shipped binary's numbers."""
    import subprocess
    model = "ServoValve"
    fmu = nh.native_fmu(model, 2)
    d = nh.unpack(fmu, tmp_path / "fmu")
    subprocess.run(["make", "-s", "-C", str(d / "sources")], check=True)
    lib = d / "sources" / f"{model}.so"
    pf, sf = nh.write_scenario(nh.scenario(model), tmp_path)
    out = tmp_path / "rebuilt.txt"
    (tmp_path / "jobs").write_text(f"{lib} {nh.token_of(fmu)} {pf} {sf} {out}\n")
    r = nh.run_host(LINUX, nh.host(LINUX), "run", str(tmp_path / "jobs"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert np.array_equal(nh.read_outputs(out), nh.host_run_all(LINUX)[1][model])


@pytest.mark.parametrize("version", [2, 3])
def test_documentation_has_the_readme_and_every_variable(version):
    import zipfile
    model = "ServoValve"
    with zipfile.ZipFile(nh.native_fmu(model, version)) as z:
        page = z.read("documentation/index.html").decode()
        names = z.namelist()
    assert "<h1>ServoValve</h1>" in page and "<table>" in page
    for v in nh.table(model).variables:
        assert f"<td>{v.name}</td>" in page
    assert "sources/Makefile" in names and ("sources/buildDescription.xml" in names) == (version == 3)


def _init_mode_outputs(path, s):
    """Outputs read in initialization mode (the provisional core), then a parameter set after init."""
    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path))
    d = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier)
    nh.fmi2_instantiate(fmu)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for kind, vr, value in s.params:
        (fmu.setBoolean if kind == "B" else fmu.setReal)([vr], [value != 0.0] if kind == "B" else [value])
    if s.in_vrs:
        fmu.setReal(s.in_vrs, list(s.inputs[0]))
    before = fmu.getReal(s.out_vrs)
    fmu.exitInitializationMode()
    after = fmu.getReal(s.out_vrs)
    kind, vr, value = next(p for p in s.params if p[0] == "R")
    with pytest.raises(FMICallException):
        fmu.setReal([vr], [value])              # parameters are fixed after initialisation
    fmu.freeInstance()
    shutil.rmtree(d, ignore_errors=True)
    return before, after


@pytest.mark.parametrize("model", nh.MODELS)
def test_outputs_in_initialization_mode_as_the_pythonfmu_fmu(model):
    s = nh.scenario(model)
    native = _init_mode_outputs(nh.native_fmu(model, 2), s)
    assert native == _init_mode_outputs(build.FMU_DIR / f"{model}.fmu", s)
    assert native[0] == native[1]
