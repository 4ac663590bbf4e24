"""Issue 32: every doStep / setup bounded, untrusted FMU states refused, in both builds.

The bounds are written once in C (fmus/fmi/hl_fmi.c: the times; components/common/
hl_integrator.c, hl_pid.c: sub-steps and sample instants per doStep; the tables: Ts,
solver_h_max, solver_rtol floors, the AsymmetricCylinder's v_piston range) and reach the
pythonfmu FMUs through their cores and the shim's fast path (hl_fmi_do_step).  Each hostile
call must give an error (fmpy raises FMICallException) within PROMPT seconds, with a log
line naming the value.  Before issue 32 these calls hung (h = inf, 1e300, t0 = inf, t = 1e15
with h = 1, a subnormal Ts / solver_h_max) or took ~0.5-1.6 s per step (v_piston = 1e5).
The states: a damaged serialized state (any flipped byte, another format version, another
build's token, a non-finite core state behind a valid checksum) is refused; a state of
another instance of the same model restores and continues bit for bit (native FMI 2 and 3,
pythonfmu).  docs/native.md "Bounds" and "FMU state" describe both.
"""
import math
import struct
import time

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback

import native_helpers as nh
from hydroleg.fmus import build

PROMPT = 2.0                     # s: "returns promptly" (a hang was forever)
BUILDS = ("native", "pythonfmu")
HEADER = 64                      # bytes of the serialized header (fmus/fmi/hl_fmi.h HL_FMI_SER_HEADER)
CHECKSUM_AT = 56
FNV_START, FNV_PRIME = 14695981039346656037, 1099511628211


@pytest.fixture(scope="module", autouse=True)
def native_fmus():
    return nh.ensure_native_fmus()


def fmu_path(model, kind):
    return nh.native_fmu(model, 2) if kind == "native" else build.FMU_DIR / f"{model}.fmu"


_UNZIPPED = {}


class Fmu2:
    """One FMI 2 instance (native or pythonfmu) through fmpy, its log collected."""

    def __init__(self, model, kind, name="i"):
        path = fmu_path(model, kind)
        key = (model, kind)
        if key not in _UNZIPPED:
            _UNZIPPED[key] = (read_model_description(str(path)), extract(str(path)))
        self.md, folder = _UNZIPPED[key]
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=folder, modelIdentifier=model, instanceName=name)
        self.log = []
        nh.fmi2_instantiate(self.fmu, self.log)

    def init(self, t0=0.0):
        self.fmu.setupExperiment(startTime=t0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        return self

    def errors(self):
        return [m for s, m in self.log if s >= 3]

    def free(self):
        self.fmu.freeInstance()


def refused_promptly(f, call, *args):
    """call(*args) raises FMICallException within PROMPT s; returns the error lines."""
    t0 = time.perf_counter()
    with pytest.raises(FMICallException):
        call(*args)
    assert time.perf_counter() - t0 < PROMPT
    return f.errors()


@pytest.mark.parametrize("kind", BUILDS)
@pytest.mark.parametrize("model", nh.MODELS)
@pytest.mark.parametrize("h", [math.inf, 1e300, math.nan, -1e-3])
def test_hostile_step_size_is_refused_promptly(model, kind, h):
    f = Fmu2(model, kind).init()
    errs = refused_promptly(f, f.fmu.doStep, 0.0, h)
    assert errs, f.log
    assert any("doStep refused" in m and "communicationStepSize" in m for m in errs), errs   # hl_fmi.c, both
    f.free()


@pytest.mark.parametrize("kind", BUILDS)
@pytest.mark.parametrize("model", ["AsymmetricCylinder", "LegMechanics", "VariableLoad", "VariableLoadHDU",
                                   "ForceController", "PID", "SignalSource"])
def test_step_below_the_resolution_of_t_is_refused(model, kind):
    """t = 1e11 s, h = 0.01 s: below 2^-40 |t| (hl_fmi.c; t + h == t for h below 1.5e-5 s there, the
    integrator's own check).  t = 1e15 s with h = 1 s (the issue's case) is beyond HL_FMI_TIME_MAX."""
    f = Fmu2(model, kind).init(t0=1e11)
    errs = refused_promptly(f, f.fmu.doStep, 1e11, 0.01)
    assert any("resolution of t" in m for m in errs), errs
    f.free()
    g = Fmu2(model, kind)
    with pytest.raises(FMICallException):      # both builds: the shim checks SetupExperiment in C too
        g.init(t0=1e15)
    assert any("startTime = 1e+15 s" in m and "HL_FMI_TIME_MAX" in m for m in g.errors()), g.log
    g.free()


@pytest.mark.parametrize("model", ["AsymmetricCylinder", "ForceController", "SignalSource"])
def test_infinite_start_time_is_refused(model):
    """SetupExperiment refuses it in both builds (the pythonfmu shim applies hl_fmi.c's bounds
    before the Python slave sees the call)."""
    for kind in BUILDS:
        f = Fmu2(model, kind)
        refused_promptly(f, f.fmu.setupExperiment, None, math.inf)
        assert any("startTime = inf" in m for m in f.errors()), (kind, f.log)
        f.free()


@pytest.mark.parametrize("model", ["SignalSource", "FlowCompensator", "VelocityCompensator", "ModeSwitch",
                                   "ForceController"])
def test_the_python_slave_gets_the_same_time_bounds(model, monkeypatch):
    """HYDROLEG_NO_FASTPATH=1: every call goes to the Python slave, whose algebraic cores have no
    sub-step to bound; the shim refuses a non-finite or absurd step before it (hl_fmi_step_refusal)."""
    monkeypatch.setenv("HYDROLEG_NO_FASTPATH", "1")
    for h in (math.inf, 1e300, -1e-3):
        f = Fmu2(model, "pythonfmu", name=f"i{h}").init()
        errs = refused_promptly(f, f.fmu.doStep, 0.0, h)
        assert any("doStep refused" in m for m in errs), errs
        f.free()


def test_fmi3_hostile_start_time_and_step_are_refused(tmp_path):
    path = nh.native_fmu("ForceController", 3)
    md = read_model_description(str(path))
    log = []
    fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=extract(str(path), tmp_path),
                    modelIdentifier="ForceController", instanceName="i")
    fmu.instantiate(logMessage=fmi3LogMessageCallback(lambda env, s, c, m: log.append(m.decode())))
    with pytest.raises(FMICallException):
        fmu.enterInitializationMode(startTime=math.inf)
    assert any("startTime = inf" in m for m in log), log
    fmu.reset()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    t0 = time.perf_counter()
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 1e300)
    assert time.perf_counter() - t0 < PROMPT
    fmu.freeInstance()


SUBNORMAL_PARAMS = [(m, v.name) for m in nh.MODELS for v in nh.table(m).parameters
                    if v.name in ("Ts", "solver_h_max", "solver_rtol")]


@pytest.mark.parametrize("kind", BUILDS)
@pytest.mark.parametrize("model,param", SUBNORMAL_PARAMS)
def test_subnormal_sample_time_and_solver_settings_are_refused(model, param, kind):
    f = Fmu2(model, kind)
    f.fmu.setupExperiment(startTime=0.0)
    f.fmu.enterInitializationMode()
    refused_promptly(f, f.fmu.setReal, [f.vr[param]], [5e-324])
    assert any(f"parameter {param} = 4.94066e-324" in m and "outside its valid range [1e-" in m
               for m in f.errors()), f.log
    f.free()


@pytest.mark.parametrize("kind", BUILDS)
def test_absurd_piston_velocity_is_an_input_error(kind):
    """|v_piston| = 1e5 m/s: was ~0.5-1.6 s per 0.1 ms step (10^6 sub-steps), now an error naming it."""
    f = Fmu2("AsymmetricCylinder", kind).init()
    f.fmu.setReal([f.vr["v_piston"]], [1e5])
    errs = refused_promptly(f, f.fmu.doStep, 0.0, 1e-4)
    assert any("input v_piston = 100000 m/s is outside its valid range [-100, 100]" in m for m in errs), errs
    f.free()


# ------------------------------------------------------------------ FMU states
def fnv1a(data: bytes, h: int = FNV_START) -> int:
    for b in data:
        h = ((h ^ b) * FNV_PRIME) & 0xFFFFFFFFFFFFFFFF
    return h


def resealed(blob: bytes) -> bytes:
    """blob with its checksum recomputed (a consistent but altered state)."""
    b = bytearray(blob)
    s = fnv1a(bytes(b[HEADER:]), fnv1a(bytes(b[:CHECKSUM_AT])))
    b[CHECKSUM_AT:HEADER] = struct.pack("=Q", s)
    return bytes(b)


def _steps(f, t, n=40, h=1e-4):
    outs = [v.valueReference for v in f.md.modelVariables if v.causality == "output" and v.type == "Real"]
    ins = [v.valueReference for v in f.md.modelVariables if v.causality == "input" and v.type == "Real"]
    rows = []
    for k in range(n):
        if ins:
            f.fmu.setReal(ins, [0.1 * math.sin(300.0 * (t + k * h)) + 0.01 * i for i in range(len(ins))])
        f.fmu.doStep(t + k * h, h)
        rows.append(f.fmu.getReal(outs))
    return rows


@pytest.mark.parametrize("kind", BUILDS)
@pytest.mark.parametrize("model", ["VariableLoadHDU", "LegMechanics", "ForceController", "ServoValve"])
def test_state_of_another_instance_continues_bit_for_bit(model, kind):
    a, b = Fmu2(model, kind, "a").init(), Fmu2(model, kind, "b").init()
    _steps(a, 0.0)
    st = a.fmu.getFMUstate()
    blob = a.fmu.serializeFMUstate(st)
    expected = _steps(a, 0.004)
    b.fmu.setFMUstate(st)                       # the in-memory state of instance a
    assert _steps(b, 0.004) == expected
    c = Fmu2(model, kind, "c").init()
    c.fmu.setFMUstate(c.fmu.deSerializeFMUstate(blob))   # and its serialized form
    assert _steps(c, 0.004) == expected
    a.fmu.freeFMUstate(st)
    for f in (a, b, c):
        f.free()


@pytest.mark.parametrize("kind", BUILDS)
def test_damaged_serialized_states_are_refused(kind):
    f = Fmu2("VariableLoadHDU", kind).init()
    _steps(f, 0.0, n=5)
    blob = bytes(f.fmu.serializeFMUstate(f.fmu.getFMUstate()))
    assert blob[:4] == b"HLFS" and struct.unpack("=I", blob[4:8])[0] == 2
    for i in sorted({4, 8, 40, 48, CHECKSUM_AT, HEADER, HEADER + 17, len(blob) // 2, len(blob) - 1}):
        bad = bytearray(blob)
        bad[i] ^= 0x10
        with pytest.raises(FMICallException):
            f.fmu.deSerializeFMUstate(bytes(bad))
    assert any("checksum mismatch" in m for m in f.errors()), f.log
    assert any("another version of the state format" in m for m in f.errors()), f.log
    f.free()


def test_a_consistent_state_of_another_build_or_with_broken_invariants_is_refused():
    """Native: the token id (another build) is checked at DeSerialize; a non-finite core state
    (checksum recomputed, so only the invariant check can see it) at SetFMUstate."""
    f = Fmu2("VariableLoadHDU", "native").init()
    _steps(f, 0.0, n=5)
    blob = bytes(f.fmu.serializeFMUstate(f.fmu.getFMUstate()))
    other_build = bytearray(blob)
    other_build[48:56] = struct.pack("=Q", 12345)
    with pytest.raises(FMICallException):
        f.fmu.deSerializeFMUstate(resealed(bytes(other_build)))
    assert any("another build of this model" in m for m in f.errors()), f.log
    np_, nu, ny, _ = struct.unpack("=4Q", blob[8:40])
    core = HEADER + 8 * (np_ + nu + ny)         # the core's state struct: st.t first
    broken = bytearray(blob)
    broken[core:core + 8] = struct.pack("=d", math.nan)
    st = f.fmu.deSerializeFMUstate(resealed(bytes(broken)))
    with pytest.raises(FMICallException):
        f.fmu.setFMUstate(st)
    assert any("state refused" in m and "not finite" in m for m in f.errors()), f.log
    f.free()


@pytest.mark.parametrize("fast", [True, False])
def test_the_pythonfmu_build_checks_the_cores_invariants_too(fast, monkeypatch):
    """pythonfmu, fast path on (the shim's C state, hl_check_state resolved from the core) or off
    (the Python slave's CCore.check_state): a non-finite core state behind a valid checksum is
    refused at SetFMUstate (fmi2Error; the pythonfmu build then stays in error until fmi2Reset,
    where the native one accepts a good state again)."""
    if not fast:
        monkeypatch.setenv("HYDROLEG_NO_FASTPATH", "1")
    f = Fmu2("VariableLoadHDU", "pythonfmu", name=f"p{fast}").init()
    _steps(f, 0.0, n=5)
    good = f.fmu.getFMUstate()
    blob = bytes(f.fmu.serializeFMUstate(good))
    after = _steps(f, 5e-4, n=3)
    f.fmu.setFMUstate(good)
    if blob[:4] == b"HLFS":      # the shim's serialized layout (fast path); else pythonfmu's own
        np_, nu, ny, _ = struct.unpack("=4Q", blob[8:40])
        core = HEADER + 8 * (np_ + nu + ny)
        broken = bytearray(blob)
        broken[core:core + 8] = struct.pack("=d", math.nan)
        broken = bytes(broken)
    else:                        # the Python slave's: JSON, the core's state base64 (slave_base.py)
        import base64
        import json
        doc = json.loads(blob.decode())
        core = bytearray(base64.b64decode(doc["core"]))
        core[0:8] = struct.pack("=d", math.nan)          # st.t, the first member of the core's state
        doc["core"] = base64.b64encode(bytes(core)).decode()
        broken = json.dumps(doc).encode()
    st = f.fmu.deSerializeFMUstate(resealed(broken) if blob[:4] == b"HLFS" else broken)
    with pytest.raises(FMICallException):
        f.fmu.setFMUstate(st)
    assert any("state refused" in m and "not finite" in m for m in f.errors()), f.log
    assert after and all(math.isfinite(v) for row in after for v in row)
    f.free()
