"""The fixed-step hot loop of the masters (ssp/masters) in C (hl_master.c), loaded through ctypes;
also the iterative master's whole macro step (hl_iterate_step: rollback, passes, IQN-ILS) and
the adaptive master's whole communication interval (hl_adaptive_step: step doubling, rollback,
the step controller).

Compiled on first use with the system C compiler into build/kernel/ (or a
temporary folder when that is not writable), under a name carrying the hash
of its source and flags.  `prepare` returns None -- and the master keeps its Python
loop -- when no compiler is there, when HYDROLEG_PY_MASTER=1, or when a
component needs the slow paths (Integer/Boolean connections).
"""
from __future__ import annotations

import ctypes
import hashlib
import math
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ..masters.fmi import functions

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "hl_master.c"
MODES = {"jacobi": 0, "gauss-seidel": 1, "multirate": 2}
# hl_fail.function: where the C loop stopped (hl_master.c, enum hl_fail_function)
FAIL_SET_REAL, FAIL_DO_STEP, FAIL_GET_REAL, FAIL_NON_FINITE, FAIL_GET_STATE, FAIL_SET_STATE = 1, 2, 3, 4, 5, 6
FUNCTIONS = {FAIL_SET_REAL: "fmi2SetReal", FAIL_DO_STEP: "fmi2DoStep", FAIL_GET_REAL: "fmi2GetReal",
             FAIL_GET_STATE: "fmi2GetFMUstate", FAIL_SET_STATE: "fmi2SetFMUstate"}
# no fused multiply-add: the iterative step's arithmetic must equal the Python reference's
EXTRA_CFLAGS = ["-ffp-contract=off"]
MAX_COLUMNS = 8      # hl_master.c HL_MAX_COLUMNS

_c_long_p = ctypes.POINTER(ctypes.c_long)
_c_double_p = ctypes.POINTER(ctypes.c_double)


class Unit(ctypes.Structure):
    _fields_ = [("c", ctypes.c_void_p), ("set_real", ctypes.c_void_p), ("do_step", ctypes.c_void_p),
                ("get_real", ctypes.c_void_p), ("n_in", ctypes.c_long), ("in_vr", ctypes.c_void_p),
                ("in_idx", ctypes.c_void_p), ("in_buf", ctypes.c_void_p), ("n_out", ctypes.c_long),
                ("out_vr", ctypes.c_void_p), ("out_buf", ctypes.c_void_p), ("mult", ctypes.c_long),
                ("get_state", ctypes.c_void_p), ("set_state", ctypes.c_void_p), ("free_state", ctypes.c_void_p)]


class Fail(ctypes.Structure):
    _fields_ = [("unit", ctypes.c_long), ("function", ctypes.c_int), ("status", ctypes.c_int),
                ("k", ctypes.c_long), ("slot", ctypes.c_long)]


class Iter(ctypes.Structure):
    """hl_iter: the iterative master's macro step (hl_master.c)."""
    _fields_ = [("n_x", ctypes.c_long), ("x_slots", ctypes.c_void_p), ("rtol", ctypes.c_double),
                ("atol", ctypes.c_double), ("max_iterations", ctypes.c_long), ("stall_rel", ctypes.c_double),
                ("stall_iters", ctypes.c_long), ("omega0", ctypes.c_double), ("rcond", ctypes.c_double),
                ("max_columns", ctypes.c_long), ("first", ctypes.c_long), ("peak", ctypes.c_void_p), ("x_last", ctypes.c_void_p),
                ("have_last", ctypes.c_long), ("states", ctypes.c_void_p),
                ("work", ctypes.c_void_p), ("change", ctypes.c_void_p), ("passes", ctypes.c_long),
                ("converged", ctypes.c_int), ("stalled", ctypes.c_int), ("worst", ctypes.c_long),
                ("c_max", ctypes.c_double)]


class Adapt(ctypes.Structure):
    """hl_adapt: the adaptive master's communication interval (hl_master.c)."""
    _fields_ = [("n_err", ctypes.c_long), ("err_slots", ctypes.c_void_p), ("n_out", ctypes.c_long),
                ("gauss_seidel", ctypes.c_int), ("grid", ctypes.c_int), ("hold_off", ctypes.c_long), ("n_hold", ctypes.c_long),
                ("rtol", ctypes.c_double), ("atol", ctypes.c_double), ("hmin", ctypes.c_double),
                ("hmax", ctypes.c_double), ("peak", ctypes.c_void_p), ("y_t", ctypes.c_void_p),
                ("y_big", ctypes.c_void_p), ("e", ctypes.c_void_p), ("states", ctypes.c_void_p),
                ("limiting", ctypes.c_void_p), ("first_seen", ctypes.c_void_p), ("n_seen", ctypes.c_long),
                ("H", ctypes.c_double), ("prev_err", ctypes.c_double), ("prev_hh", ctypes.c_double),
                ("h_first", ctypes.c_double), ("stalls", ctypes.c_long),
                ("accepted", ctypes.c_long), ("rejected", ctypes.c_long), ("forced", ctypes.c_long),
                ("stalled", ctypes.c_long), ("do_steps", ctypes.c_long),
                ("h_min", ctypes.c_double), ("h_max", ctypes.c_double),
                ("status", ctypes.c_int), ("fail_t", ctypes.c_double), ("fail_h", ctypes.c_double)]


# hl_adapt.status
AD_OK, AD_FAIL_FMI, AD_NONFINITE_AT_MIN = 0, 1, 2

_lib = None
_tried = False


def _compile() -> Path:
    from hydroleg.fmus import paths
    from hydroleg.fmus.toolchain import CFLAGS, compiler
    flags = [*CFLAGS, *EXTRA_CFLAGS]
    digest = hashlib.sha256(SOURCE.read_bytes() + " ".join(flags).encode()).hexdigest()[:12]
    for d in (paths.KERNEL_DIR,
              Path(tempfile.gettempdir()) / "hydroleg_kernel"):
        lib = d / f"hl_master_{digest}.so"
        if lib.exists():
            return lib
        try:
            d.mkdir(parents=True, exist_ok=True)
            tmp = d / f".{lib.name}.{os.getpid()}"
            subprocess.run([compiler(), *flags, str(SOURCE), "-o", str(tmp), "-lm"], check=True,
                           capture_output=True, text=True)
            os.replace(tmp, lib)     # atomic: concurrent first uses do not see half a file
            return lib
        except (OSError, subprocess.CalledProcessError):
            continue
    raise RuntimeError("cannot compile ssp/kernel/hl_master.c")


def library():
    """The loaded kernel, or None (no compiler / HYDROLEG_PY_MASTER=1)."""
    global _lib, _tried
    if os.environ.get("HYDROLEG_PY_MASTER") == "1":
        return None
    if not _tried:
        _tried = True
        try:
            lib = ctypes.CDLL(str(_compile()))
            lib.hl_master_run.argtypes = [ctypes.POINTER(Unit), ctypes.c_long, _c_double_p, ctypes.c_int,
                                          ctypes.c_double, ctypes.c_double, ctypes.c_long, ctypes.c_long,
                                          _c_double_p, ctypes.c_long, _c_long_p, ctypes.c_long, _c_long_p,
                                          ctypes.c_long, ctypes.c_long, ctypes.POINTER(Fail)]
            lib.hl_master_run.restype = ctypes.c_int
            lib.hl_master_time_unit.argtypes = [ctypes.POINTER(Unit), _c_double_p, ctypes.c_long,
                                                ctypes.c_long, ctypes.c_double]
            lib.hl_master_time_unit.restype = ctypes.c_double
            lib.hl_iterate_step.argtypes = [ctypes.POINTER(Unit), ctypes.c_long, _c_double_p, ctypes.c_double,
                                            ctypes.c_double, ctypes.POINTER(Iter), ctypes.POINTER(Fail)]
            lib.hl_iterate_step.restype = ctypes.c_int
            lib.hl_iterate_free.argtypes = [ctypes.POINTER(Unit), ctypes.c_long, ctypes.POINTER(ctypes.c_void_p)]
            lib.hl_iterate_free.restype = ctypes.c_long
            lib.hl_adaptive_step.argtypes = [ctypes.POINTER(Unit), ctypes.c_long, _c_double_p, ctypes.c_double,
                                             ctypes.c_double, ctypes.POINTER(Adapt), ctypes.POINTER(Fail)]
            lib.hl_adaptive_step.restype = ctypes.c_int
            lib.hl_adaptive_run.argtypes = [ctypes.POINTER(Unit), ctypes.c_long, _c_double_p, ctypes.c_double,
                                            ctypes.c_double, ctypes.c_long, ctypes.c_long, ctypes.POINTER(Adapt),
                                            ctypes.POINTER(Fail), _c_double_p, ctypes.c_long, _c_long_p,
                                            ctypes.c_long, _c_long_p, _c_long_p]
            lib.hl_adaptive_run.restype = ctypes.c_int
            _lib = lib
        except (RuntimeError, OSError):
            _lib = None
    return _lib


class Kernel:
    """One run's units, laid out for hl_master_run: each unit's FMI functions (``fn``), its
    instance (``handle``) and its place in ``signals`` (``ports``, ssp/masters/layout.py);
    ``in_idx``: the slots feeding each unit's Real inputs, if not its ports' own."""

    def __init__(self, lib, units, mults, signals: np.ndarray, mode: str, rec: np.ndarray, perm: np.ndarray,
                 every: int, hold: tuple[int, int] = (0, 0), in_idx=None):
        self.lib = lib
        self.hold_off, self.n_hold = hold   # Gauss-Seidel: outputs copied to signals[hold_off:] each step
        self.units = units
        self.arr = (Unit * len(units))()
        self._keep = []
        base = signals.ctypes.data
        for cu, u, m, ix in zip(self.arr, units, mults, in_idx or [u.ports.in_idx for u in units]):
            f, p = u.fn, u.ports
            idx = np.ascontiguousarray(ix, dtype=np.int64)
            self._keep.append(idx)
            cu.c = u.handle
            cu.set_real = ctypes.cast(f["fmi2SetReal"], ctypes.c_void_p).value
            cu.do_step = ctypes.cast(f["fmi2DoStep"], ctypes.c_void_p).value
            cu.get_real = ctypes.cast(f["fmi2GetReal"], ctypes.c_void_p).value
            cu.n_in = p.n_real_in
            cu.in_vr = ctypes.addressof(p.in_vr)
            cu.in_idx = idx.ctypes.data
            cu.in_buf = base + 8 * p.in_start
            cu.n_out = p.n_real_out
            cu.out_vr = ctypes.addressof(p.out_vr)
            cu.out_buf = base + 8 * p.out_start
            cu.mult = m
            for field, name in (("get_state", "fmi2GetFMUstate"), ("set_state", "fmi2SetFMUstate"),
                                ("free_state", "fmi2FreeFMUstate")):
                if name in f:
                    setattr(cu, field, ctypes.cast(f[name], ctypes.c_void_p).value)
        if not (rec.flags.c_contiguous and rec.dtype == np.float64 and signals.flags.c_contiguous):
            raise ValueError("kernel needs C-contiguous float64 buffers")
        self.signals = signals.ctypes.data_as(_c_double_p)
        self.mode = MODES[mode]
        self.rec, self.n_cols = rec, rec.shape[1] - 1
        self.rec_p = rec.ctypes.data_as(_c_double_p)
        self.perm = np.ascontiguousarray(perm, dtype=np.int64)
        self.perm_p = self.perm.ctypes.data_as(_c_long_p)
        self.every = every
        self.rows = ctypes.c_long(0)
        self.fail = Fail()

    def run(self, t0: float, h: float, k0: int, k1: int, rows_done: int) -> tuple[int, Fail]:
        """Steps [k0, k1); returns (rows recorded so far, Fail with unit -1 when all went well)."""
        self.rows.value = rows_done
        self.lib.hl_master_run(self.arr, len(self.units), self.signals, self.mode, t0, h, k0, k1,
                               self.rec_p, self.n_cols, self.perm_p, self.every, ctypes.byref(self.rows),
                               self.hold_off, self.n_hold, ctypes.byref(self.fail))
        return self.rows.value, self.fail


def prepare(units, mults, signals, mode, rec, perm, every, slow: bool, hold: tuple[int, int] = (0, 0),
            in_idx=None):
    """A kernel for the recorded fixed-step loop; None (the master keeps its Python loop) without
    a compiler, with HYDROLEG_PY_MASTER=1, or when ``slow`` (Integer / Boolean connections)."""
    if slow or mode not in MODES:
        return None
    lib = library()
    if lib is None:
        return None
    if hold[1] and (mode != "gauss-seidel" or hold[0] + hold[1] > len(signals)):
        raise ValueError(f"kernel: a held copy {hold} is for Gauss-Seidel within the signal array")
    return Kernel(lib, units, mults, signals, mode, rec, perm, every, hold, in_idx)


def prepare_step(units, signals, mode: str, in_idx=None, hold: tuple[int, int] = (0, 0)):
    """A kernel for single unrecorded steps (kern.run(t, h, 0, 1, 0)): the adaptive master's
    passes (Gauss-Seidel, ``hold`` its delay lines' copy as prepare's, or Jacobi) and the
    iterative master's; None where prepare would give none."""
    return prepare(units, [1] * len(units), signals, mode, np.zeros((1, 1)), np.zeros(0, dtype=np.intp),
                   1 << 62, slow=False, hold=hold, in_idx=in_idx)


def time_unit(fmu, in_vr, in_buf, out_vr, out_buf, series: np.ndarray, n_steps: int, h: float) -> float:
    """Seconds per step of setReal + doStep + getReal on one instantiated fmpy FMU2Slave, called
    from C like the hot loop calls them (the benchmark's FMI-call floor)."""
    lib = library()
    if lib is None:
        raise RuntimeError("no C kernel (no compiler, or HYDROLEG_PY_MASTER=1)")
    f = functions(fmu)
    u = Unit()
    u.c = fmu.component
    u.set_real = ctypes.cast(f["fmi2SetReal"], ctypes.c_void_p).value
    u.do_step = ctypes.cast(f["fmi2DoStep"], ctypes.c_void_p).value
    u.get_real = ctypes.cast(f["fmi2GetReal"], ctypes.c_void_p).value
    u.n_in, u.in_vr, u.in_buf = len(in_buf) if series.size else 0, ctypes.addressof(in_vr), ctypes.addressof(in_buf)
    u.n_out, u.out_vr, u.out_buf = len(out_buf), ctypes.addressof(out_vr), ctypes.addressof(out_buf)
    u.mult = 1
    data = np.ascontiguousarray(series if series.size else np.zeros((1, 1)), dtype=np.float64)
    dt = lib.hl_master_time_unit(ctypes.byref(u), data.ctypes.data_as(_c_double_p), len(data), n_steps, h)
    if dt < 0:
        raise RuntimeError("an FMI call failed while timing")
    return dt / n_steps


class _KeptStates:
    """A rollback master's step in C over ``kern``, keeping one FMU state per unit in ``states``
    between steps."""
    kern: Kernel
    states: ctypes.Array

    def free(self, skip=()) -> None:
        """fmi2FreeFMUstate on the states kept (not on the units whose index is in ``skip``)."""
        for i in skip:
            self.states[i] = None
        self.kern.lib.hl_iterate_free(self.kern.arr, len(self.kern.units), self.states)


class IterateStep(_KeptStates):
    """The iterative master's macro step in C (hl_iterate_step) over the units and signals of a
    single-step Gauss-Seidel kernel (prepare_step): ``step(t, h)`` saves the FMU states,
    iterates with the IQN-ILS update to a fixed point (or a stall, or max_iterations) and
    leaves the last pass in the signals (the first guess: the values at the last two points
    extrapolated linearly); the states are kept between steps (fmi2GetFMUstate
    overwrites them) until ``free``.  ``peak`` (the largest |x| so far) is updated in place."""

    def __init__(self, kern: Kernel, x_slots: np.ndarray, peak: np.ndarray, rtol: float, atol: float,
                 max_iterations: int, stall: tuple[float, int], iqn: tuple[float, int, float], first: int = 0):
        if kern.mode != MODES["gauss-seidel"] or kern.n_hold:
            raise ValueError("kernel: the iterative step runs on a Gauss-Seidel step kernel without held copy")
        omega0, max_columns, rcond = iqn
        if not 1 <= max_columns <= MAX_COLUMNS:
            raise ValueError(f"kernel: IQN-ILS keeps 1 .. {MAX_COLUMNS} columns, not {max_columns}")
        if not (peak.dtype == np.float64 and peak.flags.c_contiguous and len(peak) == len(x_slots)):
            raise ValueError("kernel: peak must be a C-contiguous float64 array, one per iterated value")
        n = len(x_slots)
        self.kern = kern
        self.x_slots = np.ascontiguousarray(x_slots, dtype=np.int64)
        self.peak, self.change, self.x_last = peak, np.zeros(n), np.zeros(n)
        self.work = np.zeros(max((7 + 3 * max_columns) * n, 1))
        self.states = (ctypes.c_void_p * len(kern.units))()
        it = self.it = Iter()
        it.n_x, it.x_slots, it.rtol, it.atol, it.max_iterations = n, self.x_slots.ctypes.data, rtol, atol, max_iterations
        it.stall_rel, it.stall_iters = stall
        it.omega0, it.rcond, it.max_columns = omega0, rcond, max_columns
        it.first = first   # units before it step once per macro step (hl_iter.first)
        it.peak, it.work, it.change = peak.ctypes.data, self.work.ctypes.data, self.change.ctypes.data
        it.x_last, it.have_last = self.x_last.ctypes.data, 0
        it.states = ctypes.addressof(self.states)

    def step(self, t: float, h: float) -> tuple[Iter, Fail]:
        """One macro step from t over h: (the outcome, Fail with unit -1 when no call failed)."""
        k = self.kern
        k.lib.hl_iterate_step(k.arr, len(k.units), k.signals, t, h, ctypes.byref(self.it), ctypes.byref(k.fail))
        return self.it, k.fail



def prepare_iterate(kern: Kernel | None, x_slots, peak, rtol, atol, max_iterations, stall, iqn,
                    first: int = 0) -> IterateStep | None:
    """The iterative master's macro step in C over ``kern`` (prepare_step's), or None without one;
    ``first``: the first unit that reads an iterated value (the ones before it step once)."""
    if kern is None:
        return None
    return IterateStep(kern, x_slots, peak, rtol, atol, max_iterations, stall, iqn, first)


class AdaptiveStep(_KeptStates):
    """The adaptive master's communication interval in C (hl_adaptive_step) over the units and
    signals of a single-step kernel (prepare_step; its mode, Gauss-Seidel with its delay lines'
    copy or Jacobi, is that of the passes): ``step(t, t_next)`` makes the
    error-controlled macro steps from t to t_next (step doubling, rollback, the controller,
    whose proposal H is carried from interval to interval); the states are kept between steps
    (fmi2GetFMUstate overwrites them) until ``free``.  ``peak`` (the largest |y| of each
    coupling signal at accepted points) is updated in place; the statistics accumulate in
    ``ad`` and ``limiting`` / ``first_seen`` (per coupling signal: how often it limited the
    step, and in which order each was first counted)."""

    def __init__(self, kern: Kernel, err_slots: np.ndarray, n_out: int, peak: np.ndarray, rtol: float,
                 atol: float, min_step: float, max_step: float, grid: bool = True):
        if kern.mode not in (MODES["jacobi"], MODES["gauss-seidel"]):
            raise ValueError("kernel: the adaptive step runs on a Jacobi or Gauss-Seidel step kernel")
        if not (peak.dtype == np.float64 and peak.flags.c_contiguous and len(peak) == len(err_slots)):
            raise ValueError("kernel: peak must be a C-contiguous float64 array, one per coupling signal")
        n = len(err_slots)
        self.kern = kern
        self.err_slots = np.ascontiguousarray(err_slots, dtype=np.int64)
        self.peak = peak
        self.y_t, self.y_big, self.e = np.zeros(max(n_out, 1)), np.zeros(max(n, 1)), np.zeros(max(n, 1))
        self.limiting, self.first_seen = np.zeros(n, dtype=np.int64), np.full(n, -1, dtype=np.int64)
        self.states = (ctypes.c_void_p * len(kern.units))()
        ad = self.ad = Adapt()
        ad.n_err, ad.err_slots, ad.n_out = n, self.err_slots.ctypes.data, n_out
        ad.gauss_seidel = int(kern.mode == MODES["gauss-seidel"])
        ad.grid = int(grid)                   # StepController.GRID: the steps quantised
        ad.hold_off, ad.n_hold = kern.hold_off, kern.n_hold
        ad.rtol, ad.atol, ad.hmin, ad.hmax = rtol, atol, min_step, max_step
        ad.peak, ad.y_t, ad.y_big, ad.e = (a.ctypes.data for a in (peak, self.y_t, self.y_big, self.e))
        ad.states = ctypes.addressof(self.states)
        ad.limiting, ad.first_seen = self.limiting.ctypes.data, self.first_seen.ctypes.data
        ad.H = max_step                       # StepController: the first proposal
        ad.h_min, ad.h_max = math.inf, 0.0

    def step(self, t: float, t_next: float) -> tuple[Adapt, Fail]:
        """The macro steps from t to t_next: (the outcome, with status AD_OK or where it stopped;
        Fail with unit -1 when no call failed)."""
        k = self.kern
        k.lib.hl_adaptive_step(k.arr, len(k.units), k.signals, t, t_next, ctypes.byref(self.ad),
                               ctypes.byref(k.fail))
        return self.ad, k.fail

    def record_into(self, rec: np.ndarray, perm: np.ndarray, every: int) -> None:
        """The buffer ``run`` records its rows in (the observer's: row j = point j * every)."""
        if not (rec.flags.c_contiguous and rec.dtype == np.float64):
            raise ValueError("kernel needs a C-contiguous float64 row buffer")
        self.rec, self.n_cols, self.every = rec, rec.shape[1] - 1, every
        self.rec_p = rec.ctypes.data_as(_c_double_p)
        self.perm = np.ascontiguousarray(perm, dtype=np.int64)
        self.perm_p = self.perm.ctypes.data_as(_c_long_p)
        self.rows, self.k_done = ctypes.c_long(0), ctypes.c_long(0)

    def run(self, t0: float, h: float, k0: int, k1: int, rows_done: int) -> tuple[Adapt, Fail, int, int]:
        """``step`` over the communication intervals k0 .. k1 - 1 of the grid t0 + k h, the rows
        recorded into record_into's buffer: (the outcome of the last interval, Fail, the rows
        recorded so far, the points reached)."""
        k = self.kern
        self.rows.value = rows_done
        k.lib.hl_adaptive_run(k.arr, len(k.units), k.signals, t0, h, k0, k1, ctypes.byref(self.ad),
                              ctypes.byref(k.fail), self.rec_p, self.n_cols, self.perm_p, self.every,
                              ctypes.byref(self.rows), ctypes.byref(self.k_done))
        return self.ad, k.fail, self.rows.value, self.k_done.value



def prepare_adaptive(kern: Kernel | None, err_slots, n_out, peak, rtol, atol, min_step,
                     max_step, grid: bool = True) -> AdaptiveStep | None:
    """The adaptive master's communication interval in C over ``kern`` (prepare_step's, Gauss-Seidel
    or Jacobi), or None without one; ``n_out``: the length of the out region (signals[:n_out]);
    ``grid``: the steps quantised (StepController.GRID)."""
    if kern is None:
        return None
    return AdaptiveStep(kern, err_slots, n_out, peak, rtol, atol, min_step, max_step, grid)
