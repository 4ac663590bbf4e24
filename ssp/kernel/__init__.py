"""The masters' stepping in C (hl_master.c; its structures and constants in hl_master.h, read by
cdecl.py), loaded through ctypes: the fixed-step loop of Jacobi, Gauss-Seidel and multirate
(hl_master_run), the iterative master's macro step (hl_iterate_step: rollback, passes, IQN-ILS)
and the adaptive master's communication interval (hl_adaptive_step / hl_adaptive_run: step
doubling, rollback, the step controller).  The one implementation of each: ssp/masters sets them
up and reports; tests/masters/oracle.py is the Python reference they are tested against.

Compiled on first use with the system C compiler (fmus.toolchain, the compiler the FMUs' cores
need too) into build/kernel/ (or a temporary folder when that is not writable), under a name
carrying the hash of its sources and flags.
"""
from __future__ import annotations

import ctypes
import functools
import math
from pathlib import Path

import numpy as np

from . import cdecl

HERE = Path(__file__).resolve().parent
HEADER_FILE = HERE / "hl_master.h"
SOURCE = HERE / "hl_master.c"
BENCH_SOURCE = HERE / "hl_bench.c"
HEADER = cdecl.read(HEADER_FILE)
C = HEADER.constants                      # every #define and enum value of hl_master.h
Unit, Fail, Iter, Adapt = (HEADER.structs[n] for n in ("hl_unit", "hl_fail", "hl_iter", "hl_adapt"))
MODES = {"jacobi": C["MODE_JACOBI"], "gauss-seidel": C["MODE_GAUSS_SEIDEL"], "multirate": C["MODE_MULTIRATE"]}
FAIL_NON_FINITE, FAIL_GET_REAL = C["FAIL_NON_FINITE"], C["FAIL_GET_REAL"]
AD_FAIL_FMI, AD_NONFINITE_AT_MIN = C["AD_FAIL_FMI"], C["AD_NONFINITE_AT_MIN"]
# the FMI function behind each hl_fail.function, per FMI version
_FAIL_CALLS = {"FAIL_SET_REAL": ("fmi2SetReal", "fmi3SetFloat64"), "FAIL_DO_STEP": ("fmi2DoStep", "fmi3DoStep"),
               "FAIL_GET_REAL": ("fmi2GetReal", "fmi3GetFloat64"),
               "FAIL_GET_STATE": ("fmi2GetFMUstate", "fmi3GetFMUState"),
               "FAIL_SET_STATE": ("fmi2SetFMUstate", "fmi3SetFMUState"),
               "FAIL_SET_INTEGER": ("fmi2SetInteger", "fmi3SetInt32"),
               "FAIL_GET_INTEGER": ("fmi2GetInteger", "fmi3GetInt32"),
               "FAIL_SET_BOOLEAN": ("fmi2SetBoolean", "fmi3SetBoolean"),
               "FAIL_GET_BOOLEAN": ("fmi2GetBoolean", "fmi3GetBoolean")}
FUNCTIONS = {C[k]: v for k, v in _FAIL_CALLS.items()}
# no fused multiply-add: the arithmetic is the oracle's (tests/masters/oracle.py), bit for bit
EXTRA_CFLAGS = ["-ffp-contract=off"]
_POINTER_FIELDS = ("set_real", "get_real", "do_step", "get_state", "set_state", "free_state",
                   "set_integer", "get_integer", "set_boolean", "get_boolean")

_c_long_p = ctypes.POINTER(ctypes.c_long)
_c_double_p = ctypes.POINTER(ctypes.c_double)


def function_name(code: int, version: int) -> str:
    """The FMI function behind hl_fail.function ``code`` for an FMU of FMI ``version``."""
    return FUNCTIONS[code][1 if version == 3 else 0]


def _compile(stem: str, sources: list[Path]) -> Path:
    from hydroleg.fmus import paths
    from hydroleg.fmus.ccompile import compile_cached
    return compile_cached(sources, paths.KERNEL_DIR, (*EXTRA_CFLAGS, f"-I{HERE}"), ("-lm",),
                          depends=(HEADER_FILE,), stem=stem)


def _declare(lib) -> None:
    P = ctypes.POINTER
    lib.hl_master_run.argtypes = [P(Unit), ctypes.c_long, _c_double_p, ctypes.c_int, ctypes.c_double,
                                  ctypes.c_double, ctypes.c_long, ctypes.c_long, _c_double_p, ctypes.c_long,
                                  _c_long_p, ctypes.c_long, _c_long_p, ctypes.c_long, ctypes.c_long, P(Fail)]
    lib.hl_iterate_step.argtypes = [P(Unit), ctypes.c_long, _c_double_p, ctypes.c_double, ctypes.c_double,
                                    P(Iter), P(Fail)]
    lib.hl_iterate_free.argtypes = [P(Unit), ctypes.c_long, P(ctypes.c_void_p)]
    lib.hl_iterate_free.restype = ctypes.c_long
    lib.hl_adaptive_step.argtypes = [P(Unit), ctypes.c_long, _c_double_p, ctypes.c_double, ctypes.c_double,
                                     P(Adapt), P(Fail)]
    lib.hl_adaptive_run.argtypes = [P(Unit), ctypes.c_long, _c_double_p, ctypes.c_double, ctypes.c_double,
                                    ctypes.c_long, ctypes.c_long, P(Adapt), P(Fail), _c_double_p, ctypes.c_long,
                                    _c_long_p, ctypes.c_long, _c_long_p, _c_long_p]


@functools.lru_cache(maxsize=None)
def library():
    """The loaded kernel (compiled on first use); RuntimeError without a C compiler."""
    lib = ctypes.CDLL(str(_compile("hl_master", [SOURCE])))
    _declare(lib)
    return lib


@functools.lru_cache(maxsize=None)
def bench_library():
    """The kernel with the benchmark's FMI-call floor (hl_bench.c)."""
    lib = ctypes.CDLL(str(_compile("hl_bench", [SOURCE, BENCH_SOURCE])))
    lib.hl_bench_time_unit.argtypes = [ctypes.POINTER(Unit), _c_double_p, ctypes.c_long, ctypes.c_long,
                                       ctypes.c_double]
    lib.hl_bench_time_unit.restype = ctypes.c_double
    return lib


def fmi_of(u) -> tuple[int, int, dict[str, int]]:
    """(instance handle, FMI version, C function addresses by hl_unit field) of a unit."""
    inst = u.instance
    return inst.handle, inst.version, inst.pointers()


def _fill_fmi(cu, handle: int, version: int, pointers: dict[str, int]) -> None:
    cu.c, cu.version = handle, version
    for name in _POINTER_FIELDS:
        setattr(cu, name, pointers.get(name) or None)


def _values(ports, own: bool) -> tuple[np.ndarray, ...]:
    """The Integer / Boolean ports of a unit as the arrays of hl_unit (vr, source or slot, slot, bool)."""
    vr = np.asarray([p.var.valueReference for p in ports], dtype=np.uint32)
    src = np.asarray([p.source if own else p.slot for p in ports], dtype=np.int64)
    slot = np.asarray([p.slot for p in ports], dtype=np.int64)
    boolean = np.asarray([p.var.type == "Boolean" for p in ports], dtype=np.int64)
    return vr, src, slot, boolean


class Kernel:
    """One run's units, laid out for the C kernel: each unit's FMI functions and instance
    (``fmi_of``), its place in ``signals`` (``ports``, ssp/masters/layout.py); ``in_idx``: the
    slots feeding each unit's Real inputs, if not its ports' own."""

    def __init__(self, lib, units, mults, signals: np.ndarray, mode: str, rec: np.ndarray, perm: np.ndarray,
                 every: int, hold: tuple[int, int] = (0, 0), in_idx=None):
        if not (rec.flags.c_contiguous and rec.dtype == np.float64 and signals.flags.c_contiguous):
            raise ValueError("kernel needs C-contiguous float64 buffers")
        self.lib = lib
        self.hold_off, self.n_hold = hold   # Gauss-Seidel: outputs copied to signals[hold_off:] each step
        self.units = units
        self.arr = (Unit * len(units))()
        self._keep = []
        for cu, u, m, ix in zip(self.arr, units, mults, in_idx or [u.ports.in_idx for u in units]):
            self._fill(cu, u, m, signals, ix)
        self.signals = signals.ctypes.data_as(_c_double_p)
        self.mode = MODES[mode]
        self.rec, self.n_cols = rec, rec.shape[1] - 1
        self.rec_p = rec.ctypes.data_as(_c_double_p)
        self.perm = np.ascontiguousarray(perm, dtype=np.int64)
        self.perm_p = self.perm.ctypes.data_as(_c_long_p)
        self.every = every
        self.rows = ctypes.c_long(0)
        self.fail = Fail()

    def _fill(self, cu, u, m: int, signals: np.ndarray, ix) -> None:
        p, base = u.ports, signals.ctypes.data
        _fill_fmi(cu, *fmi_of(u))
        idx = np.ascontiguousarray(ix, dtype=np.int64)
        vin, vout = _values(p.other_in_ports, True), _values(p.other_out_ports, False)
        self._keep += [idx, *vin, *vout]
        cu.n_in, cu.in_vr, cu.in_idx, cu.in_buf = p.n_real_in, ctypes.addressof(p.in_vr), idx.ctypes.data, \
            base + 8 * p.in_start
        cu.n_out, cu.out_vr, cu.out_buf = p.n_real_out, ctypes.addressof(p.out_vr), base + 8 * p.out_start
        cu.mult = m
        cu.n_vin, cu.n_vout = len(p.other_in_ports), len(p.other_out_ports)
        cu.vin_vr, cu.vin_src, cu.vin_slot, cu.vin_bool = (a.ctypes.data for a in vin)
        cu.vout_vr, _, cu.vout_slot, cu.vout_bool = (a.ctypes.data for a in vout)

    def run(self, t0: float, h: float, k0: int, k1: int, rows_done: int) -> tuple[int, Fail]:
        """Steps [k0, k1); returns (rows recorded so far, Fail with unit -1 when all went well)."""
        self.rows.value = rows_done
        self.lib.hl_master_run(self.arr, len(self.units), self.signals, self.mode, t0, h, k0, k1,
                               self.rec_p, self.n_cols, self.perm_p, self.every, ctypes.byref(self.rows),
                               self.hold_off, self.n_hold, ctypes.byref(self.fail))
        return self.rows.value, self.fail


def prepare(units, mults, signals, mode, rec, perm, every, hold: tuple[int, int] = (0, 0),
            in_idx=None) -> Kernel:
    """A kernel for the recorded fixed-step loop (``mode``: a key of MODES)."""
    if hold[1] and (mode != "gauss-seidel" or hold[0] + hold[1] > len(signals)):
        raise ValueError(f"kernel: a held copy {hold} is for Gauss-Seidel within the signal array")
    return Kernel(library(), units, mults, signals, mode, rec, perm, every, hold, in_idx)


def prepare_step(units, signals, mode: str, in_idx=None, hold: tuple[int, int] = (0, 0)) -> Kernel:
    """A kernel for single unrecorded steps (kern.run(t, h, 0, 1, 0)): the passes of the adaptive
    master (Gauss-Seidel, ``hold`` its delay lines' copy as prepare's, or Jacobi), of ECCO and of
    the iterative master."""
    return prepare(units, [1] * len(units), signals, mode, np.zeros((1, 1)), np.zeros(0, dtype=np.intp),
                   1 << 62, hold=hold, in_idx=in_idx)


def time_unit(fmi: tuple[int, int, dict[str, int]], in_vr, in_buf, out_vr, out_buf, series: np.ndarray,
              n_steps: int, h: float) -> float:
    """Seconds per step of set-Real + do-step + get-Real on one instantiated FMU (``fmi``: its
    handle, FMI version and functions, as fmi_of gives them), called from C as the kernel calls
    them (the benchmark's FMI-call floor)."""
    u = Unit()
    _fill_fmi(u, *fmi)
    u.n_in, u.in_vr, u.in_buf = len(in_buf) if series.size else 0, ctypes.addressof(in_vr), ctypes.addressof(in_buf)
    u.n_out, u.out_vr, u.out_buf = len(out_buf), ctypes.addressof(out_vr), ctypes.addressof(out_buf)
    u.mult = 1
    data = np.ascontiguousarray(series if series.size else np.zeros((1, 1)), dtype=np.float64)
    dt = bench_library().hl_bench_time_unit(ctypes.byref(u), data.ctypes.data_as(_c_double_p), len(data),
                                            n_steps, h)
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
    extrapolated linearly; the Integer / Boolean ones, ``o_slots``, iterated plainly); the
    states are kept between steps (the get-state call overwrites them) until ``free``.  ``peak``
    (the largest |x| so far) is updated in place.  Stall and IQN-ILS constants: hl_master.h."""

    def __init__(self, kern: Kernel, x_slots: np.ndarray, o_slots: np.ndarray, peak: np.ndarray, rtol: float,
                 atol: float, max_iterations: int, first: int = 0):
        if kern.mode != MODES["gauss-seidel"] or kern.n_hold:
            raise ValueError("kernel: the iterative step runs on a Gauss-Seidel step kernel without held copy")
        if not (peak.dtype == np.float64 and peak.flags.c_contiguous and len(peak) == len(x_slots)):
            raise ValueError("kernel: peak must be a C-contiguous float64 array, one per iterated value")
        n, n_o, cols = len(x_slots), len(o_slots), C["HL_IQN_COLUMNS"]
        self.kern = kern
        self.x_slots = np.ascontiguousarray(x_slots, dtype=np.int64)
        self.o_slots = np.ascontiguousarray(o_slots, dtype=np.int64)
        self.peak, self.change, self.x_last, self.o_change = peak, np.zeros(n), np.zeros(n), np.zeros(n_o)
        self.work = np.zeros(max((7 + 3 * cols) * n + n_o, 1))
        self.states = (ctypes.c_void_p * len(kern.units))()
        it = self.it = Iter()
        it.n_x, it.x_slots, it.n_o, it.o_slots = n, self.x_slots.ctypes.data, n_o, self.o_slots.ctypes.data
        it.rtol, it.atol, it.max_iterations = rtol, atol, max_iterations
        it.stall_rel, it.stall_iters = C["HL_STALL_REL"], C["HL_STALL_ITERS"]
        it.omega0, it.rcond, it.max_columns = C["HL_IQN_OMEGA0"], C["HL_IQN_RCOND"], cols
        it.first = first   # units before it step once per macro step (hl_iter.first)
        it.peak, it.work, it.change = peak.ctypes.data, self.work.ctypes.data, self.change.ctypes.data
        it.o_change = self.o_change.ctypes.data
        it.x_last, it.have_last = self.x_last.ctypes.data, 0
        it.states = ctypes.addressof(self.states)

    def step(self, t: float, h: float) -> tuple[Iter, Fail]:
        """One macro step from t over h: (the outcome, Fail with unit -1 when no call failed)."""
        k = self.kern
        k.lib.hl_iterate_step(k.arr, len(k.units), k.signals, t, h, ctypes.byref(self.it), ctypes.byref(k.fail))
        return self.it, k.fail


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
        ad.grid = int(grid)                   # the steps quantised to the grid of sizes
        ad.hold_off, ad.n_hold = kern.hold_off, kern.n_hold
        ad.rtol, ad.atol, ad.hmin, ad.hmax = rtol, atol, min_step, max_step
        ad.peak, ad.y_t, ad.y_big, ad.e = (a.ctypes.data for a in (peak, self.y_t, self.y_big, self.e))
        ad.states = ctypes.addressof(self.states)
        ad.limiting, ad.first_seen = self.limiting.ctypes.data, self.first_seen.ctypes.data
        ad.H = max_step                       # the controller's first proposal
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
