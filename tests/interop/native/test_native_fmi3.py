"""Native FMI 3.0 FMUs: valid, and in fmpy (FMU3Slave) equal to their FMI 2.0 twins bit for bit."""
import math

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback
from fmpy.validation import validate_fmu

import native_helpers as nh

ERROR = 3


@pytest.fixture(scope="module", autouse=True)
def native_fmus():
    return nh.ensure_native_fmus()


@pytest.mark.parametrize("model", nh.MODELS)
def test_fmpy_validate_finds_no_problem(model):
    assert validate_fmu(str(nh.native_fmu(model, 3))) == []


@pytest.mark.parametrize("model", nh.MODELS)
def test_fmi3_fmu_equals_its_fmi2_twin(model):
    s = nh.scenario(model)
    fmi3 = nh.run_fmi3_in_fmpy(nh.native_fmu(model, 3), s)
    fmi2 = nh.run_fmi2_in_fmpy(nh.native_fmu(model, 2), s)
    assert np.array_equal(fmi3, fmi2)
    assert np.array_equal(fmi3, nh.pythonfmu_outputs(model))


def test_same_value_references_as_fmi2_plus_time():
    for m in nh.MODELS:
        v2 = {v.name: v.valueReference for v in read_model_description(str(nh.native_fmu(m, 2))).modelVariables}
        md3 = read_model_description(str(nh.native_fmu(m, 3)))
        v3 = {v.name: v.valueReference for v in md3.modelVariables}
        assert v3.pop("time") == len(v2)
        assert v3 == v2, m


class Fmu3:
    """A native FMI 3 instance through fmpy with its log collected."""

    def __init__(self, model, tmp_path):
        self.model = model
        path = nh.native_fmu(model, 3)
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU3Slave(guid=self.md.instantiationToken, unzipDirectory=extract(str(path), tmp_path),
                             modelIdentifier=model, instanceName="i")
        self.log = []
        self.fmu.instantiate(logMessage=fmi3LogMessageCallback(
            lambda env, status, cat, msg: self.log.append((status, msg.decode()))))

    def status(self, fn, *args):
        try:
            fn(*args)
            return 0
        except FMICallException as e:
            return e.status

    def errors(self):
        return [m for s, m in self.log if s == ERROR]


def test_fmi3_bad_input_is_fmi3Error_naming_the_variable(tmp_path):
    f = Fmu3("VariableLoadHDU", tmp_path)
    assert f.status(f.fmu.doStep, 0.0, 1e-3) == ERROR                       # before initialisation
    assert "fmi3DoStep is not allowed in the instantiated state" in f.errors()[-1]
    f.fmu.enterInitializationMode()
    assert f.status(f.fmu.setFloat64, [f.vr["Vg1"]], [0.0]) == ERROR
    assert "parameter Vg1 = 0" in f.errors()[-1] and "(0, inf)" in f.errors()[-1]
    assert f.status(f.fmu.exitInitializationMode) == ERROR                   # the error state
    f.fmu.reset()
    f.fmu.enterInitializationMode()
    f.fmu.exitInitializationMode()
    f.fmu.doStep(0.0, 1e-3)
    f.fmu.setFloat64([f.vr["u"]], [math.nan])
    assert f.status(f.fmu.doStep, 1e-3, 1e-3) == ERROR
    assert "input u = nan" in f.errors()[-1] and "not finite" in f.errors()[-1]
    f.fmu.freeInstance()


def test_fmi3_wrong_token_and_time_variable(tmp_path):
    f = Fmu3("SignalSource", tmp_path)
    f.fmu.enterInitializationMode(startTime=0.5)
    f.fmu.exitInitializationMode()
    f.fmu.doStep(0.5, 0.25)
    assert f.fmu.getFloat64([f.vr["time"]]) == [0.75]
    assert f.status(f.fmu.setFloat64, [f.vr["time"]], [0.0]) == ERROR
    f.fmu.freeInstance()
    bad = FMU3Slave(guid="{not-this-fmu}", unzipDirectory=f.fmu.unzipDirectory, modelIdentifier="SignalSource")
    with pytest.raises(Exception):
        bad.instantiate()


def test_fmi3_state_round_trip_and_serialization(tmp_path):
    f = Fmu3("VariableLoadHDU", tmp_path)
    f.fmu.enterInitializationMode()
    f.fmu.exitInitializationMode()
    u, out = f.vr["u"], [f.vr["F_out"], f.vr["p1"], f.vr["xv"]]
    t = 0.0
    for _ in range(50):
        f.fmu.setFloat64([u], [0.3]); f.fmu.doStep(t, 1e-4); t += 1e-4
    st = f.fmu.getFMUState()
    blob = f.fmu.serializeFMUState(st)
    assert bytes(blob[:4]) == b"HLFS"

    def run(t):
        for _ in range(50):
            f.fmu.setFloat64([u], [-0.2]); f.fmu.doStep(t, 1e-4); t += 1e-4
        return f.fmu.getFloat64(out)

    first = run(t)
    f.fmu.setFMUState(st)
    assert run(t) == first
    f.fmu.setFMUState(f.fmu.deserializeFMUState(blob))
    assert run(t) == first
    f.fmu.freeFMUState(st)
    with pytest.raises(FMICallException):
        f.fmu.deserializeFMUState(blob[:-8])
    assert "malformed state" in f.errors()[-1]
    f.fmu.freeInstance()
