"""The shim's C fast path (fmus/shim/fmi2_shim.c): same answers as the Python path, same errors."""
import math
import os

import numpy as np
import pytest

from hydroleg.ssp import packing
from hydroleg.ssp.master import simulate_ssp

FMI_ERROR = 3


@pytest.fixture
def python_path():
    """Run with every FMI call through pythonfmu (the slave reads the variable at initialisation)."""
    os.environ["HYDROLEG_NO_FASTPATH"] = "1"
    yield
    del os.environ["HYDROLEG_NO_FASTPATH"]


def _run(name, stop, step):
    r = simulate_ssp(str(packing.ssp_path(name)), stop, step)
    return r.columns, np.asarray(r.data)


@pytest.mark.parametrize("name,stop,step", [("hdu-step", 0.05, 1e-3), ("hdu-compensation", 0.05, 1e-3),
                                            ("leg-position-fl", 0.02, 2.5e-4), ("leg-position", 0.12, 2.5e-4)])
def test_fast_path_is_bit_identical_to_the_python_path(request, name, stop, step):
    fast_cols, fast = _run(name, stop, step)
    request.getfixturevalue("python_path")
    slow_cols, slow = _run(name, stop, step)
    assert fast_cols == slow_cols
    assert np.array_equal(fast, slow)
    assert np.ptp(fast, axis=0).max() > 0      # something moved


def test_fast_path_lease_never_reaches_the_importer_log(raw_fmu):
    f = raw_fmu("VariableLoadHDU")
    f.set("u", 0.2)
    assert f.step(1e-3) == 0
    assert not any("attach" in m or "hydroleg-fastpath" in m for s, m in f.log), f.log


def test_fast_path_non_finite_input_and_sticky_error(raw_fmu):
    f = raw_fmu("LegMechanics")
    assert f.step(1e-3) == 0
    assert f.set("F_hip", math.nan) == 0
    assert f.step(1e-3) == FMI_ERROR
    msg = [m for s, m in f.log if s == FMI_ERROR][-1]
    assert "LegMechanics" in msg and "F_hip" in msg
    assert f.step(1e-3) == FMI_ERROR           # the instance stays in error


def test_parameters_after_initialisation_still_refused_beside_the_fast_path(raw_fmu):
    f = raw_fmu("VariableLoadHDU")
    assert f.step(1e-3) == 0
    assert f.set("Ap", 1e-3) == FMI_ERROR      # not an input: handled by the Python slave
    assert any("fixed after initialisation" in m for s, m in f.log)


def test_fmu_state_round_trip_through_both_paths(raw_fmu):
    """Get the state after fast-path steps, restore it, step again: identical outputs."""
    import ctypes
    f = raw_fmu("VariableLoadHDU")
    f.run({"u": 0.3}, 0.01, 1e-4)
    st = ctypes.c_void_p()
    assert f.inst.get_state(st) == 0
    t0 = f.t
    f.run({"u": -0.2}, 0.005, 1e-4)
    first = f.get("F_out", "p1", "xv")
    assert f.inst.set_state(st) == 0
    f.t = t0
    f.run({"u": -0.2}, 0.005, 1e-4)
    assert f.get("F_out", "p1", "xv") == first
    f.inst.free_state(st)


@pytest.fixture
def python_master(monkeypatch):
    """Run the masters' Python reference (tests/masters/oracle.py) instead of ssp/kernel/hl_master.c."""
    from oracle import python_masters
    python_masters(monkeypatch)


@pytest.mark.filterwarnings("ignore:adaptive master:RuntimeWarning")
@pytest.mark.parametrize("master", ["jacobi", "gauss-seidel", "multirate", "adaptive", "adaptive/jacobi",
                                    "iterative"])
@pytest.mark.parametrize("name,stop,step", [("hdu-compensation", 0.05, 1e-3), ("leg-position", 0.12, 2.5e-4)])
def test_c_kernel_is_bit_identical_to_the_python_oracle(request, master, name, stop, step):
    """(adaptive: its whole communication interval in C, hl_adaptive_step, with Gauss-Seidel
    passes, its default, or Jacobi passes; iterative: its whole macro step in C, hl_iterate_step)"""
    master, _, coupling = master.partition("/")
    kw = {"coupling": coupling} if coupling else {}
    fast = simulate_ssp(str(packing.ssp_path(name)), stop, step, master=master, **kw)
    request.getfixturevalue("python_master")
    slow = simulate_ssp(str(packing.ssp_path(name)), stop, step, master=master, **kw)
    assert fast.columns == slow.columns
    assert np.array_equal(np.asarray(fast.data), np.asarray(slow.data))
    assert np.array_equal(fast.time, slow.time)


@pytest.mark.parametrize("name,stop", [("leg-support-phases", 0.1), ("leg-support-imc", 0.1)])
def test_iterative_step_in_c_is_bit_identical_to_python_with_the_same_stats(request, name, stop):
    """The iterative master's macro step in C (rollback, passes, convergence and stall tests,
    IQN-ILS with its explicit least squares) against the Python reference, 400 steps of
    0.25 ms: the same rows and the same statistics (iterations, max_iterations_used, stalls)."""
    from hydroleg.ssp.archive import open_ssp
    from hydroleg.ssp.master import Simulation
    from hydroleg.ssp.reader import read_ssd

    def run():
        with open_ssp(packing.ssp_path(name)) as folder:
            sim = Simulation(read_ssd(folder))
            r = sim.run(stop, 2.5e-4, master="iterative")
            return r, sim
    fast, sim = run()
    request.getfixturevalue("python_master")
    slow, _ = run()
    assert fast.columns == slow.columns
    assert np.array_equal(np.asarray(fast.data), np.asarray(slow.data))
    assert fast.stats == slow.stats
    n = round(stop / 2.5e-4)
    assert fast.stats["iterated_signals"] >= 3 and fast.stats["iterations"] > 2 * n, fast.stats


@pytest.mark.parametrize("name,first", [("leg-support-phases", 10), ("leg-support-imc", 5)])
def test_iterative_steps_the_units_before_the_first_iterated_input_once(monkeypatch, name, first):
    """The units before the first one that reads an iterated value see the same inputs in every
    pass: stepped once per macro step, not saved or restored (Iterative.first).  The same bits
    as stepping every unit in every pass, in C and in Python."""
    from hydroleg.ssp.archive import open_ssp
    from hydroleg.ssp.master import Simulation
    from hydroleg.ssp.masters import iterative
    from hydroleg.ssp.reader import read_ssd
    seen = []

    def run():
        with open_ssp(packing.ssp_path(name)) as folder:
            return Simulation(read_ssd(folder)).run(0.05, 2.5e-4, master="iterative")
    setup = iterative.Iterative.setup

    def every_unit(self, ex):
        setup(self, ex)
        seen.append(self.first)
        self.first = 0
    once = run()
    monkeypatch.setattr(iterative.Iterative, "setup", every_unit)
    all_units = run()
    assert seen == [first]
    assert np.array_equal(np.asarray(once.data), np.asarray(all_units.data))
    assert once.stats == all_units.stats
    from oracle import python_masters
    monkeypatch.setattr(iterative.Iterative, "setup", setup)
    python_masters(monkeypatch)
    python = run()
    assert np.array_equal(np.asarray(once.data), np.asarray(python.data))


@pytest.mark.filterwarnings("ignore:adaptive master:RuntimeWarning")
@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("name,stop,step", [("leg-position", 0.1, 2.5e-4), ("leg-support-imc", 0.1, 2.5e-4),
                                            ("hdu-step", 0.3, 1e-3)])
def test_adaptive_step_in_c_is_bit_identical_to_python_with_the_same_stats(monkeypatch, name, stop, step, coupling):
    """The adaptive master's communication interval in C (hl_adaptive_step: step doubling,
    rollback, the step controller, the statistics) against the Python oracle: the same
    rows, times and statistics (accepted, rejected, forced, do_steps, h_min, limiting ...),
    with Gauss-Seidel passes and with Jacobi passes.  (hdu-step with Gauss-Seidel passes meets
    the default rtol 1e-3 at every 1 ms step: rtol 1e-6 there, for rejections.)"""
    from oracle import python_masters

    from hydroleg.ssp.archive import open_ssp
    from hydroleg.ssp.master import Simulation
    from hydroleg.ssp.reader import read_ssd

    def run():
        with open_ssp(packing.ssp_path(name)) as folder:
            return Simulation(read_ssd(folder)).run(stop, step, master="adaptive", coupling=coupling, **tol)
    tol = {"rtol": 1e-6} if (name, coupling) == ("hdu-step", "gauss-seidel") else {}
    fast = run()
    python_masters(monkeypatch)
    slow = run()
    for other in (slow,):
        assert fast.columns == other.columns
        assert np.array_equal(np.asarray(fast.data), np.asarray(other.data))
        assert np.array_equal(fast.time, other.time)
        assert fast.stats == other.stats
        assert list(fast.stats["limiting"]) == list(other.stats["limiting"])
    n = round(stop / step)
    assert fast.stats["accepted"] > n and fast.stats["rejected"] > 0, fast.stats
    assert fast.stats["coupling"] == coupling


@pytest.mark.parametrize("name", ["leg-position", "leg-support-pid"])
def test_iterative_with_nothing_left_to_iterate_is_gauss_seidel_bit_for_bit(name):
    """The cylinders' rod position and velocity are start-of-step inputs (held at t), the
    valves meet the cylinders through transmission lines and the controllers sample: nothing
    is iterated there, and the iterative master gives Gauss-Seidel's rows bit for bit."""
    from hydroleg.ssp.archive import open_ssp
    from hydroleg.ssp.master import Simulation
    from hydroleg.ssp.reader import read_ssd

    def run(master):
        with open_ssp(packing.ssp_path(name)) as folder:
            return Simulation(read_ssd(folder)).run(0.1, 2.5e-4, master=master)
    it, gs = run("iterative"), run("gauss-seidel")
    # held: x_piston, v_piston and F_hold of both cylinders, q_hold of each valve with a steady start
    held = {"leg-position": 8, "leg-support-pid": 7}[name]
    assert it.stats["iterated_signals"] == 0 and it.stats["start_of_step_held"] == held
    assert it.stats["iterations"] == 400
    assert np.array_equal(np.asarray(it.data), np.asarray(gs.data))


@pytest.mark.filterwarnings("ignore:adaptive master:RuntimeWarning")
def test_adaptive_run_loop_in_c_records_every_nth_row_and_calls_on_row(monkeypatch):
    """The adaptive master's run loop in C (hl_adaptive_run: the intervals and their rows,
    in chunks; one chunk per row when someone waits for the rows): every 4th row, each handed
    to on_row as it comes, with the bits of the plain run's rows and of the loop in Python
    over the C intervals (Adaptive.advance of the base class)."""
    from hydroleg.ssp.archive import open_ssp
    from hydroleg.ssp.master import Simulation
    from hydroleg.ssp.masters import adaptive, base
    from hydroleg.ssp.reader import read_ssd
    from hydroleg.ssp.recorder import Recorder

    def run(recorder=None):
        with open_ssp(packing.ssp_path("leg-position")) as folder:
            return Simulation(read_ssd(folder)).run(0.05, 2.5e-4, master="adaptive", recorder=recorder)
    seen = []
    every = run(Recorder(every=4, on_row=lambda t, row: seen.append((t, row.copy()))))
    plain = run()
    monkeypatch.setattr(adaptive.Adaptive, "advance", base.Algorithm.advance)
    per_point = run()
    assert np.array_equal(np.asarray(plain.data), np.asarray(per_point.data)) and plain.stats == per_point.stats
    assert np.allclose(every.time, np.arange(51) * 1e-3)
    assert np.array_equal(np.asarray(every.data), np.asarray(plain.data)[::4])
    assert [t for t, _ in seen] == list(every.time)
    assert all(np.array_equal(row[1:], np.asarray(every.data)[i]) for i, (_, row) in enumerate(seen))


def test_c_hot_loop_records_every_nth_row_and_calls_on_row():
    from hydroleg.ssp.archive import open_ssp
    from hydroleg.ssp.master import Simulation
    from hydroleg.ssp.reader import read_ssd
    from hydroleg.ssp.recorder import Recorder
    rows = []
    with open_ssp(packing.ssp_path("hdu-step")) as folder:
        r = Simulation(read_ssd(folder)).run(0.1, 1e-3, recorder=Recorder(every=10, on_row=lambda t, row: rows.append(t)))
    assert np.allclose(r.time, np.arange(11) * 0.01)
    assert np.allclose(rows, np.arange(11) * 0.01)


@pytest.mark.parametrize("master", ["iterative", "adaptive"])
def test_rollback_masters_are_bit_identical_with_the_state_in_c(request, master):
    """With the fast path on the shim copies the FMU state itself (buffers + core state); with it
    off pythonfmu does (fmus/slave_base.py): the rollback masters give the same bits."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        fast = simulate_ssp(str(packing.ssp_path("leg-position-fl")), 0.02, 2.5e-4, master=master)
        request.getfixturevalue("python_path")
        slow = simulate_ssp(str(packing.ssp_path("leg-position-fl")), 0.02, 2.5e-4, master=master)
    assert fast.columns == slow.columns
    assert np.array_equal(np.asarray(fast.data), np.asarray(slow.data))


def test_state_copy_is_refused_after_reset_and_bad_bytes_are_refused(raw_fmu):
    import ctypes
    f = raw_fmu("AsymmetricCylinder")
    f.run({"qA": 1e-6}, 0.002, 1e-4)
    st = ctypes.c_void_p()
    assert f.inst.get_state(st) == 0
    # serialized: a copy of the buffers and the core state; a truncated copy is an error, no crash
    rc, blob = f.inst.serialize_state(st)
    assert rc == 0 and blob
    st2 = ctypes.c_void_p()
    assert f.inst.deserialize_state(blob[:-8], st2) == FMI_ERROR
    assert any("malformed state" in m for s, m in f.log if s == FMI_ERROR), f.log
    assert f.inst.reset() == 0
    assert f.inst.set_state(st) == FMI_ERROR
    assert any("cannot be restored after fmi2Reset" in m for s, m in f.log if s == FMI_ERROR), f.log
    assert f.inst.free_state(st) == 0 and not st


# -- issue 32 item 3: the fast path never steps a core the slave rebuilt ---------------
H = 1e-3


class _Valve:
    """One ServoValve instance through fmpy's FMU2Slave (public calls only)."""

    def __init__(self, folder, md):
        from fmpy.fmi2 import FMU2Slave
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier="ServoValve", instanceName="sv")
        self.s.instantiate()
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        self.s.setReal([self.vr["u"]], [0.5])

    def steps(self, t0, n):
        out = []
        for k in range(n):
            self.s.doStep(t0 + k * H, H)
            out.append(self.s.getReal([self.vr[v] for v in ("xv", "qA", "qB")]))
        return out

    def close(self):
        self.s.terminate()
        self.s.freeInstance()


def _init_state_sequence(folder, md, rebuild_steps):
    """Instantiate, EnterInitializationMode, GetFMUstate, ExitInitializationMode, DoStep x
    rebuild_steps, SetFMUstate (the state of initialization mode), GetReal of the Boolean
    parameter spool_exact (through pythonfmu), then three steps from t0."""
    v = _Valve(folder, md)
    st = v.s.getFMUstate()
    v.s.exitInitializationMode()
    v.steps(0.0, rebuild_steps)
    v.s.setFMUstate(st)
    assert v.s.getReal([v.vr["spool_exact"]]) == [1.0]
    out = v.steps(0.0, 3)
    v.s.freeFMUstate(st)
    v.close()
    return out


@pytest.fixture
def servo_valve(tmp_path):
    from fmpy import extract, read_model_description
    from hydroleg.fmus import build
    path = build.FMU_DIR / "ServoValve.fmu"
    return extract(path, unzipdir=str(tmp_path / "sv")), read_model_description(path)


@pytest.mark.parametrize("fast", [True, False])
def test_restoring_an_initialization_mode_state_steps_a_fresh_core(servo_valve, monkeypatch, fast):
    """Issue 32 item 3: the slave rebuilds its core there (the restored state holds no core
    state; before the fix the shim then stepped the freed one: valgrind invalid reads and
    writes in hl_step).  SetFMUstate keeps the FMI mode, so the three steps after it are
    those of a fresh run from that state: bit for bit, on the fast path and on the Python path."""
    if not fast:
        monkeypatch.setenv("HYDROLEG_NO_FASTPATH", "1")
    folder, md = servo_valve
    fresh = _Valve(folder, md)
    fresh.s.exitInitializationMode()
    expected = fresh.steps(0.0, 3)
    fresh.close()
    assert np.ptp(np.asarray(expected), axis=0).max() > 0     # the spool moved
    assert _init_state_sequence(folder, md, rebuild_steps=3) == expected
    assert _init_state_sequence(folder, md, rebuild_steps=0) == expected   # a fresh run restored to it
