"""FMI 3.0 through our own binding (ssp/binding) and our masters: a native FMI 3.0 FMU driven
alone equals its FMI 2.0 twin bit for bit (life cycle, steps, state save / restore, the
per-instance loggers), and a shipped system built with the native FMI 3.0 FMUs (`--fmus
native-fmi3`) gives the CSV of the native FMI 2.0 build, bit for bit, under each master."""
import ctypes
import math
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

from hydroleg.fmus import paths
from hydroleg.ssp import binding, packing
from hydroleg.ssp.binding.callbacks import FORWARD, LogEnv, fmi2_logger_address
from hydroleg.ssp.master import simulate_ssp

OK, WARNING, ERROR = binding.OK, binding.WARNING, binding.ERROR
H = 1e-4


def _fmu(model: str, version: int):
    return paths.NATIVE_DIR / f"fmi{version}" / f"{model}.fmu"


class Driven:
    """One native FMU instance through the binding, with its own log."""

    def __init__(self, model: str, version: int, name: str = "x"):
        path = _fmu(model, version)
        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log: list[tuple[str, int, str, str]] = []
        self.inst = binding.load(self.dir, self.md, name, lambda *m: self.log.append(m))
        self.ins = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.outs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.bools = [v.name for v in self.md.modelVariables if binding.kind(v.type) == binding.BOOLEAN]

    def vr(self, names):
        return (binding.ValueReference * max(len(names), 1))(*[self.vars[n].valueReference for n in names])

    def start(self, reals: dict, bools: dict) -> None:
        i = self.inst
        assert i.instantiate() == OK and i.handle, self.log
        assert i.set_debug_logging(["logStatusWarning", "logStatusError"]) == OK
        assert i.enter_initialization_mode(0.0, stop_time=1.0) == OK, self.log
        for k, v in reals.items():
            assert i.set_real(self.vr([k]), (ctypes.c_double * 1)(v)) == OK, self.log
        for k, v in bools.items():
            assert i.set_boolean(self.vr([k]), [v]) == OK, self.log
        assert i.exit_initialization_mode() == OK, self.log

    def booleans(self) -> list[bool]:
        out = (self.inst.BOOLEAN * max(len(self.bools), 1))()
        assert self.inst.get_boolean(self.vr(self.bools), out, len(self.bools)) == OK
        return [bool(b) for b in out[:len(self.bools)]]

    def steps(self, t: float, n: int, phase: float = 0.0) -> np.ndarray:
        """n steps from t with sine inputs; the outputs after each."""
        i, ivr, ovr = self.inst, self.vr(self.ins), self.vr(self.outs)
        u = (ctypes.c_double * max(len(self.ins), 1))()
        y = (ctypes.c_double * len(self.outs))()
        rows = []
        for k in range(n):
            for j in range(len(self.ins)):
                u[j] = 0.1 * math.sin(300.0 * (t + k * H) + phase) + 0.01 * j
            assert i.set_real(ivr, u, len(self.ins)) == OK, self.log
            assert i.do_step(t + k * H, H) == OK, self.log
            assert i.get_real(ovr, y, len(self.outs)) == OK, self.log
            rows.append(list(y))
        return np.array(rows)

    def close(self, terminate: bool = True) -> None:
        if terminate:
            assert self.inst.terminate() == OK
        assert self.inst.free_instance() == OK and not self.inst.handle
        self.inst.unload()
        shutil.rmtree(self.dir, ignore_errors=True)


def _life(model: str, version: int) -> dict:
    """Instantiate, initialise (a Real and the Boolean parameters flipped where the model has
    them), 40 steps, state saved, 20 steps, restored, the 20 steps again, terminate."""
    d = Driven(model, version)
    reals = {"solver_h_max": 5e-5} if "solver_h_max" in d.vars else {}
    bools = {b: str(d.vars[b].start).lower() not in ("true", "1") for b in d.bools   # the other value
             if b in ("solver_stiff", "spool_exact", "anti_windup")}
    d.start(reals, bools)
    got = {"bools": d.booleans(), "first": d.steps(0.0, 40)}
    state = ctypes.c_void_p()
    assert d.inst.get_state(state) == OK and state
    got["after"] = d.steps(40 * H, 20, phase=1.0)
    assert d.inst.set_state(state) == OK
    got["again"] = d.steps(40 * H, 20, phase=1.0)
    st, blob = d.inst.serialize_state(state)
    assert st == OK and blob
    assert d.inst.free_state(state) == OK and not state
    if version == 3:   # fmi3DoStep's out-arguments: a whole step, no event, no early return
        assert d.inst.last_successful_time == pytest.approx(60 * H)
        assert not (d.inst.event_handling_needed or d.inst.terminate_simulation or d.inst.early_return)
    d.close()
    got["log"] = [m[1:] for m in d.log]
    return got


@pytest.mark.parametrize("model", ["VariableLoadHDU", "ServoValve", "ForceController", "LegMechanics"])
def test_binding_drives_a_native_fmi3_fmu_as_its_fmi2_twin_bit_for_bit(model):
    two, three = _life(model, 2), _life(model, 3)
    assert three["bools"] == two["bools"]
    for k in ("first", "after", "again"):
        assert np.array_equal(three[k], two[k]), k
    assert np.array_equal(three["again"], three["after"])     # the restored state steps as before
    assert np.ptp(three["first"], axis=0).max() > 0           # something moved
    assert three["log"] == two["log"]


@pytest.mark.parametrize("version", [2, 3])
def test_each_instance_logs_through_its_own_callback(version):
    """No process-wide router: an error of one instance reaches its own logger only, named."""
    a, b = Driven("VariableLoadHDU", version, "a"), Driven("VariableLoadHDU", version, "b")
    for d in (a, b):
        d.start({}, {})
    assert a.inst.set_real(a.vr(["u"]), (ctypes.c_double * 1)(math.nan)) == OK
    assert a.inst.do_step(0.0, H) == ERROR
    assert b.steps(0.0, 2).shape == (2, len(b.outs)) and not b.log
    name, status, category, message = a.log[-1]
    assert (name, status, category) == ("a", ERROR, "logStatusError")
    assert "input u = nan" in message
    a.close(terminate=False)
    b.close()


@pytest.mark.parametrize("version", [2, 3])
def test_status_names_and_failing_calls_are_the_versions_own(version):
    d = Driven("SignalSource", version)
    assert d.inst.function_name("get_real") == ("fmi2GetReal" if version == 2 else "fmi3GetFloat64")
    assert d.inst.status_name(ERROR) == f"fmi{version}Error"
    assert set(d.inst.pointers()) == set(binding.POINTER_KEYS)
    assert all(d.inst.pointers().values())                       # the native FMUs export them all
    d.inst.token = "{not-this-fmu}"
    assert d.inst.instantiate() == ERROR and not d.inst.handle   # NULL: the token does not match
    assert any(w in m[3].lower() for m in d.log for w in ("token", "guid")), d.log
    d.close(terminate=False)


def test_fmi2_logger_formats_the_variadic_arguments():
    """hl_logger.c: the message formatted (also past its stack buffer) and forwarded with the
    instance's environment."""
    got = []
    fwd = FORWARD(lambda env, name, status, cat, msg: got.append((env, name, status, cat, msg)))
    env = LogEnv(fwd)
    logger = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                              ctypes.c_char_p)(fmi2_logger_address())   # a format without arguments
    logger(ctypes.addressof(env), b"hdu", 3, b"logStatusError", b"100%% plain")
    fn = ctypes.cast(fmi2_logger_address(), ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                                                              ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p,
                                                              ctypes.c_int))
    fn(ctypes.addressof(env), b"hdu", 1, b"logStatusWarning", b"%s = %d", b"x", 42)
    long = b"y" * 3000
    fn(ctypes.addressof(env), b"hdu", 1, b"logStatusWarning", b"%s:%d", long, 7)
    assert got[0][1:] == (b"hdu", 3, b"logStatusError", b"100% plain")
    assert got[0][0] == ctypes.addressof(env)
    assert got[1][1:] == (b"hdu", 1, b"logStatusWarning", b"x = 42")
    assert got[2][4] == long + b":7"


# ------------------------------------------------------------------ systems through the masters
MASTERS = ["jacobi", "gauss-seidel", "multirate", "iterative", "adaptive", "ecco"]
SYSTEMS = {"hdu-step": 0.3, "leg-position": 0.05}      # (stop time)
CASES = [(n, m) for n in SYSTEMS for m in MASTERS if not (m == "ecco" and n == "hdu-step")]   # (no power bond)


def _csv(tmp_path, name: str, build: str, master: str, stop: float) -> bytes:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # the energy checks' warnings: the same each way
        r = simulate_ssp(str(packing.ssp_path(name, build)), stop, packing.defaults(name).step, master=master)
    return r.to_csv(tmp_path / f"{name}-{build}-{master}.csv").read_bytes()


def _oracle():
    """tests/masters/oracle.py: the Python reference of the masters' stepping."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("oracle", Path(__file__).parent.parent / "masters" / "oracle.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("loop", ["c", "oracle"])
@pytest.mark.parametrize("name,master", CASES)
def test_a_system_of_native_fmi3_fmus_gives_the_csv_of_its_fmi2_build(tmp_path, monkeypatch, name, master, loop):
    """In C (the product; FMI 3.0 signatures dispatched there, ssp/kernel/hl_master.c) and in the
    Python reference of the stepping (the same FMI calls through the binding)."""
    if loop == "oracle":
        _oracle().python_masters(monkeypatch)
    stop = SYSTEMS[name]
    fmi2 = _csv(tmp_path, name, "native", master, stop)
    fmi3 = _csv(tmp_path, name, "native-fmi3", master, stop)
    assert fmi3 == fmi2
    assert fmi3.count(b"\n") > 10


def test_a_run_of_fmi3_fmus_says_so_and_checks_float64_parameters():
    """Result.meta names the FMI 3.0 build; a Float64 parameter takes a number only, and its
    range is the FMU's (the FMU refuses, naming it)."""
    from hydroleg.ssp.master import CosimError
    from hydroleg.ssp.reader import SSPError
    path = str(packing.ssp_path("hdu-step", "native-fmi3"))
    r = simulate_ssp(path, 0.01)
    assert r.meta["fmus"] == "native-fmi3", r.meta
    with pytest.raises(SSPError, match="variable 'K0' is Float64, got 'stiff'"):
        simulate_ssp(path, 0.01, parameters={"hdu.K0": "stiff"})
    with pytest.raises(CosimError, match="K0"):
        simulate_ssp(path, 0.01, parameters={"hdu.K0": -1.0})
