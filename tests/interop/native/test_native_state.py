"""FMU state of the native FMI 2.0 FMUs: restore, serialize (the shim's "HLFS" layout), refuse bad bytes."""
import ctypes

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

import native_helpers as nh
from hydroleg.fmus import build

MODEL = "VariableLoadHDU"


@pytest.fixture(scope="module", autouse=True)
def native_fmus():
    return nh.ensure_native_fmus()


def _instance(path, tmp_path, name):
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), tmp_path / name),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    nh.fmi2_instantiate(fmu)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def _steps(fmu, vr, t, u, n=50, h=1e-4):
    for _ in range(n):
        fmu.setReal([vr["u"]], [u])
        fmu.doStep(t, h)
        t += h
    return t, fmu.getReal([vr["F_out"], vr["p1"], vr["xv"]])


def test_restore_after_steps_and_after_terminate(tmp_path):
    fmu, vr = _instance(nh.native_fmu(MODEL, 2), tmp_path, "a")
    t, _ = _steps(fmu, vr, 0.0, 0.3)
    st = fmu.getFMUstate()
    t1, first = _steps(fmu, vr, t, -0.2)
    fmu.setFMUstate(st)
    assert _steps(fmu, vr, t, -0.2)[1] == first
    fmu.terminate()                    # frees the core; the state brings it back
    fmu.setFMUstate(st)
    assert _steps(fmu, vr, t, -0.2)[1] == first
    fmu.freeFMUstate(st)
    fmu.freeInstance()


def test_serialized_state_of_the_pythonfmu_fmu_restores_in_the_native_fmu(tmp_path):
    """Same layout, same buffers, same core state: a pythonfmu FMU's state continues natively, bit for bit."""
    py, vr = _instance(build.FMU_DIR / f"{MODEL}.fmu", tmp_path, "py")
    t, _ = _steps(py, vr, 0.0, 0.3)
    blob = py.serializeFMUstate(py.getFMUstate())
    assert bytes(blob[:4]) == b"HLFS"
    _, expected = _steps(py, vr, t, -0.2)
    nat, _ = _instance(nh.native_fmu(MODEL, 2), tmp_path, "native")
    nat.setFMUstate(nat.deSerializeFMUstate(blob))
    assert _steps(nat, vr, t, -0.2)[1] == expected
    py.terminate(); py.freeInstance(); nat.freeInstance()


def test_bad_bytes_and_other_models_states_are_refused(tmp_path):
    fmu, vr = _instance(nh.native_fmu(MODEL, 2), tmp_path, "a")
    blob = fmu.serializeFMUstate(fmu.getFMUstate())
    for bad in (blob[:-8], blob[:20], b"XXXX" + bytes(blob[4:])):
        with pytest.raises(FMICallException):
            fmu.deSerializeFMUstate(bad)
    other, _ = _instance(nh.native_fmu("ServoValve", 2), tmp_path, "other")
    with pytest.raises(FMICallException):
        other.deSerializeFMUstate(blob)
    zeros = ctypes.create_string_buffer(64)     # not a state of this FMU: refused, no crash
    with pytest.raises(FMICallException):
        fmu.setFMUstate(ctypes.cast(zeros, ctypes.c_void_p))
    fmu.freeInstance(); other.freeInstance()
