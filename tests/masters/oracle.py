"""The Python reference of the masters' stepping: the test oracle of ssp/kernel/hl_master.c.

The product steps in C only (one implementation per master); this module keeps, for the tests,
the same algorithms written in Python over ssp/masters/io.py, with the same FMI calls in the same
order and the same arithmetic (scalar sums in index order, no BLAS), so that a run through the
oracle and a run through C give the same rows and statistics bit for bit
(tests/masters/test_fast_path.py).  The constants come from hl_master.h (kernel.C); the
adaptive master's step-size grid roots are written out here as in the C table.

Use: ``python_masters(monkeypatch)`` makes Simulation.run build the oracle's class for each
master name.
"""
from __future__ import annotations

import collections
import math

import numpy as np

from hydroleg.ssp import kernel
from hydroleg.ssp.masters import simulation as _simulation
from hydroleg.ssp.masters.adaptive import Adaptive
from hydroleg.ssp.masters.base import Algorithm
from hydroleg.ssp.masters.gauss_seidel import GaussSeidel
from hydroleg.ssp.masters.io import SavedStates
from hydroleg.ssp.masters.iterative import Iterative
from hydroleg.ssp.masters.jacobi import Jacobi, Multirate

C = kernel.C
OMEGA0, MAX_COLUMNS, RCOND = C["HL_IQN_OMEGA0"], C["HL_IQN_COLUMNS"], C["HL_IQN_RCOND"]
STALL_REL, STALL_ITERS = C["HL_STALL_REL"], C["HL_STALL_ITERS"]
SAFETY, FMIN, FMAX = C["AD_SAFETY"], C["AD_FMIN"], C["AD_FMAX"]
# the step-size grid max_step 2^(-k/4): 2^(-i/4), i = 0..3, and the octave k // 4
GRID_ROOTS = (1.0, 0.8408964152537145, 0.7071067811865476, 0.5946035575013605)
GRID_K_MAX, SNAP = C["AD_GRID_K_MAX"], C["AD_SNAP"]


# ----------------------------------------------------------------- fixed step
class PyJacobi(Jacobi):
    def initialize(self, t0: float) -> None:
        self.mult = self.decimation()

    advance = Algorithm.advance

    def do_step(self, t: float, h: float) -> float:
        io, k = self.ex.io, self.grid.index(t)
        due = [(u, m) for u, m in zip(self.ex.units, self.mult) if k % m == 0]
        for u, m in due:
            io.set_inputs(u, t)
        for u, m in due:
            io.do_step(u, t, m * h)
        for u, m in due:
            io.get_outputs(u, t + h)
        return h


class PyMultirate(Multirate, PyJacobi):
    pass


class PyGaussSeidel(GaussSeidel):
    def initialize(self, t0: float) -> None:
        pass

    advance = Algorithm.advance

    def do_step(self, t: float, h: float) -> float:
        io, layout = self.ex.io, self.ex.layout
        if layout.n_hold:   # the delay lines: the outputs at t
            layout.signals[layout.hold_off:] = layout.out_region
        for u in self.ex.units:
            io.set_inputs(u, t)
            io.do_step(u, t, h)
            io.get_outputs(u, t + h)
        return h


# ------------------------------------------------------------------ adaptive
class StepController:
    GRID = True    # quantise the steps (module docstring); ECCO's controller does not

    def __init__(self, min_step: float, max_step: float):
        self.hmin, self.hmax = min_step, max_step
        self.H = max_step          # the proposal, carried across communication points

    def grid_floor(self, h: float) -> float:
        """The largest max_step 2^(-k/4) <= h (the smallest of the grid for a tinier h)."""
        k = 0
        g = self.hmax
        while g > h and k < GRID_K_MAX:
            k += 1
            g = self.hmax * GRID_ROOTS[k % 4] * 0.5 ** (k // 4)
        return g

    def quantise(self, H: float) -> float:
        """The free step for the proposal H: rounded down to the grid, at least min_step."""
        return max(self.hmin, self.grid_floor(H)) if self.GRID else H

    def snap(self, h: float) -> float:
        """A step to a communication point (or half of what is left): the grid size within
        SNAP of h, else h."""
        if not self.GRID:
            return h
        g = self.grid_floor(h * (1 + SNAP))
        return g if g >= h * (1 - SNAP) else h

    def first(self, rem: float) -> tuple[float, bool]:
        """The first step to try with ``rem`` left to the next communication point, and
        whether it lands there; a step that would leave a sliver is split into two equal ones."""
        if self.H >= rem - 1e-9 * self.hmin:
            hh, land = self.snap(rem), True
        elif self.H > 0.5 * rem:
            hh, land = self.snap(0.5 * rem), False
        else:
            hh, land = self.quantise(self.H), False
        self.prev_err, self.prev_hh, self.stalls, self.h_first = math.inf, hh, 0, hh
        return hh, land

    def at_min(self, hh: float) -> bool:
        return hh <= self.hmin * (1 + 1e-9)

    def not_falling(self, err: float, hh: float, finite: bool) -> bool:
        """The error did not fall with H twice in a row (less than with the square root of the
        step ratio, an empirical order below 1/2): no step-size error (typically a sampled
        controller's output jumps at a grid point and a component passes it on within the
        step, which the big step sees a step later than the half steps whatever H)."""
        self.stalls = self.stalls + 1 if finite and err >= self.prev_err * math.sqrt(hh / self.prev_hh) else 0
        return self.stalls >= 2

    def reject(self, err: float, hh: float, finite: bool) -> float:
        """The step to try after ``hh`` was rejected with ``err``."""
        self.prev_err, self.prev_hh = err, hh
        f = FMIN if not finite else min(1.0, max(FMIN, SAFETY * err ** -0.5))
        self.H = max(self.hmin, hh * f)
        return self.quantise(self.H)

    def accept(self, err: float, hh: float, land: bool) -> None:
        """The proposal after ``hh`` was accepted with ``err``."""
        f = FMAX if err == 0.0 else min(FMAX, max(FMIN, SAFETY * err ** -0.5))
        H_new = min(self.hmax, max(self.hmin, hh * f))
        if land and hh < self.H and err <= 1.0:
            H_new = max(H_new, self.H)   # cut short by the grid, not by the error
        elif err > 1.0:   # the estimate said nothing about H: back to the first try, or up
            H_new = min(self.hmax, max(self.h_first, FMAX * hh))
        self.H = H_new




class PyAdaptive(Adaptive):
    def initialize(self, t0: float) -> None:
        ex = self.ex
        self.peak = np.abs(self.out_region[self.err_idx])
        self.y_t = self.out_region.copy()
        self.states = SavedStates(ex.units, ex.failures)
        self.control = StepController(self.min_step, self.max_step)
        self.c_step = None

    advance = Algorithm.advance

    def do_step(self, t: float, h: float) -> float:
        t_next = self.grid.point(self.grid.index(t) + 1)
        landed = False
        while not landed:
            t, landed = self._macro_step(t, t_next)
        return h

    def _macro_step(self, t: float, t_next: float) -> tuple[float, bool]:
        """One accepted macro step from t towards t_next: (where it ended, whether at t_next)."""
        ctl, st = self.control, self.st
        hh, land = ctl.first(t_next - t)
        self.y_t[:] = self.out_region
        self.states.save(t)
        while True:
            err, e, finite, y_half = self._estimate(t, hh)
            at_min = ctl.at_min(hh)
            stalled = ctl.not_falling(err, hh, finite)
            if err > 1.0 and e is not None:   # which signal limits the step
                worst = self.ex.layout.slot_names[self.err_slots[int(np.nanargmax(e)) if finite else
                                                                 int(np.argmax(~np.isfinite(e)))]]
                self.limiting[worst] = self.limiting.get(worst, 0) + 1
            if finite and (err <= 1.0 or at_min or stalled):
                if err > 1.0:
                    st["forced" if at_min else "stalled"] += 1
                break
            if not finite and at_min:
                raise self._nonfinite_at_min(t, hh)
            st["rejected"] += 1
            self.states.restore(t)
            self.out_region[:] = self.y_t
            hh, land = ctl.reject(err, hh, finite), False
        self.states.free()
        st["accepted"] += 1
        st["h_min"] = min(st["h_min"], hh)
        st["h_max"] = max(st["h_max"], hh)
        np.maximum(self.peak, np.abs(y_half), out=self.peak)
        ctl.accept(err, hh, land)
        return (t_next, True) if land else (t + hh, False)

    def _estimate(self, t: float, hh: float):
        """Step doubling from the states at t: (err, the errors per signal or None, finite, the
        outputs after the two half steps, which the signals then hold).  A non-finite output in
        any of the three passes makes the estimate non-finite, (inf, None, False, None), and
        skips the passes after it: the signals keep that pass's outputs."""
        if not self._pass(t, hh):
            return math.inf, None, False, None
        y_big = self.out_region[self.err_idx]
        self.states.restore(t)
        self.out_region[:] = self.y_t
        half = 0.5 * hh
        if not (self._pass(t, half) and self._pass(t + half, hh - half)):
            return math.inf, None, False, None
        y_half = self.out_region[self.err_idx]
        e, err = None, 0.0
        if len(self.err_idx):
            o = self.options
            e = np.abs(y_big - y_half) / (o.atol + o.rtol * np.maximum(np.abs(y_half), self.peak))
            err = float(e.max())
        return err, e, math.isfinite(err), y_half

    def _pass(self, t: float, hh: float) -> bool:
        """One pass of an estimate (Gauss-Seidel or Jacobi), counted; whether all its Real
        outputs are finite."""
        self.st["do_steps"] += len(self.ex.units)
        if self.coupling == "gauss-seidel":
            return self._gauss_seidel(t, hh)
        return self._jacobi(t, hh) and bool(np.isfinite(self.out_region[self.real_out]).all())

    def _gauss_seidel(self, t: float, hh: float) -> bool:
        """One Gauss-Seidel step, the Gauss-Seidel master's: the delay lines' copy of the outputs
        at t, then each unit in turn gets its inputs, steps and publishes its outputs; False
        when a unit's Real output is not finite (the units after it are not stepped, as in C)."""
        io, layout = self.ex.io, self.ex.layout
        if layout.n_hold:
            layout.signals[layout.hold_off:] = layout.out_region
        for u in self.ex.units:
            io.set_inputs(u, t)
            io.do_step(u, t, hh)
            io.get_outputs(u, t + hh, check_finite=False)
            p = u.ports
            if p.n_real_out and p.out_view.dot(p.out_zero) != 0.0:   # nan: an output is not finite
                return False
        return True

    def _jacobi(self, t: float, hh: float) -> bool:
        """One Jacobi step; False when the C pass stopped at a non-finite output, True otherwise
        (the Python pass reads every output: the caller judges their finiteness)."""
        ex = self.ex
        for u in ex.units:
            ex.io.set_inputs(u, t)
        for u in ex.units:
            ex.io.do_step(u, t, hh)
        for u in ex.units:
            ex.io.get_outputs(u, t + hh, check_finite=False)
        return True


# ----------------------------------------------------------------- iterative
def _dot(a: list[float], b: list[float]) -> float:
    s = 0.0
    for ai, bi in zip(a, b):
        s += ai * bi
    return s


def _larger(a: float, b: float) -> float:
    return a if a > b else b


def least_squares(columns: list[list[float]], b: list[float]) -> tuple[list[int], list[float]]:
    """min |V alpha - b| over ``columns`` (the columns of V, newest first), the dropped ones
    left out: (indices of the kept columns, their alpha)."""
    qs: list[list[float]] = []
    rs: list[list[float]] = []         # rs[k]: column k of R (its entries 0 .. k)
    keep: list[int] = []
    rmax = 0.0
    for j, v in enumerate(columns):
        norm0 = math.sqrt(_dot(v, v))
        q, rcol = list(v), []
        for qo in qs:
            rk = _dot(qo, q)
            q = [qi - rk * oi for qi, oi in zip(q, qo)]
            rcol.append(rk)
        rjj = math.sqrt(_dot(q, q))
        if not rjj > RCOND * _larger(rmax, norm0):
            continue
        rmax = _larger(rmax, rjj)
        qs.append([qi / rjj for qi in q])
        rs.append(rcol + [rjj])
        keep.append(j)
    c, b = [], list(b)
    for q in qs:
        ck = _dot(q, b)
        b = [bi - ck * qi for bi, qi in zip(b, q)]
        c.append(ck)
    alpha = [0.0] * len(qs)
    for k in range(len(qs) - 1, -1, -1):
        acc = c[k]
        for m in range(k + 1, len(qs)):
            acc = acc - rs[m][k] * alpha[m]
        alpha[k] = acc / rs[k][k]
    return keep, alpha


class IQNILS:
    """The accelerator of one step: ``x = update(x, H(x))`` after each pass."""

    def __init__(self, rtol: float, atol: float):
        self.rtol, self.atol = rtol, atol
        self.dR: collections.deque = collections.deque(maxlen=MAX_COLUMNS)   # columns of V
        self.dX: collections.deque = collections.deque(maxlen=MAX_COLUMNS)   # columns of W
        self.s = self.r_prev = self.xt_prev = None

    def update(self, x: np.ndarray, xt: np.ndarray) -> np.ndarray:
        """The next iterate from the last one, ``x``, and its image ``xt`` = H(x)."""
        if self.s is None:
            self.s = self.atol + self.rtol * np.maximum(np.abs(x), np.abs(xt))
        r = (xt - x) / self.s              # elementwise: correctly rounded, as in C
        if self.r_prev is not None:
            self.dR.append((r - self.r_prev).tolist())
            self.dX.append((xt - self.xt_prev).tolist())
        self.r_prev, self.xt_prev = r, xt
        if not self.dR:
            return x + OMEGA0 * (xt - x)
        keep, alpha = least_squares(list(reversed(self.dR)), (-r).tolist())
        ws = [self.dX[len(self.dX) - 1 - j] for j in keep]
        out = []
        for i, xi in enumerate(xt.tolist()):
            acc = 0.0
            for w, a in zip(ws, alpha):
                acc = acc + w[i] * a
            out.append(xi + acc)
        return np.array(out)


class _Progress:
    """The smallest largest change of a step so far and the iterations since it halved."""
    def __init__(self):
        self.best, self.since_best = math.inf, 0


class PyIterative(Iterative):
    def initialize(self, t0: float) -> None:
        ex = self.ex
        n_o = ex.layout.n_out_region
        self.feed = np.zeros(2 * max(n_o, 1))
        self.idx_feed = self._input_slots(n_o)
        self.x_last = None
        self.states = SavedStates(ex.units[self.first:], ex.failures)

    advance = Algorithm.advance

    def do_step(self, t: float, h: float) -> float:
        n_o = self.ex.layout.n_out_region
        self.y_t[:] = self.out_region
        self.feed[n_o:n_o + n_o] = self.y_t
        self.states.save(t)
        it, converged, change, o_change = self._iterate(t, h)
        if not converged:
            raise self._no_fixed_point(t, it, change, o_change)
        self.st["iterations"] += it + 1
        self.st["max_iterations_used"] = max(self.st["max_iterations_used"], it + 1)
        self.states.free()
        return h

    def _iterate(self, t: float, h: float):
        """Passes from the states at t until a fixed point: (iterations - 1, converged, the
        last changes relative to atol + rtol |y| of the Real and of the other iterated values)."""
        rtol, atol = self.options.rtol, self.options.atol
        x, o = self.y_t[self.x_slots], self.y_t[self.o_slots]
        accel, progress = IQNILS(rtol, atol), _Progress()
        np.maximum(self.peak, np.abs(x), out=self.peak)
        x, self.x_last = (x if self.x_last is None else x + (x - self.x_last)), x
        for it in range(self.options.max_iterations):
            xt, ot = self._evaluate(t, h, x, o, first=self.first if it else 0)
            change = np.abs(xt - x) / (atol + rtol * np.abs(xt))
            o_change = np.where(ot == o, 0.0, np.inf)
            if np.all(change <= 1.0) and np.all(o_change <= 1.0):
                return it, True, change, o_change
            if not np.all(np.isfinite(change)):
                return it, False, change, o_change
            if self._stalled(progress, change, o_change, x, xt):
                return it, True, change, o_change
            self.states.restore(t)
            x, o = accel.update(x, xt), ot
        return it, False, change, o_change

    def _stalled(self, progress: _Progress, change, o_change, x, xt) -> bool:
        """A step the iteration cannot resolve further: the FMUs' own noise floor (an FMU with an
        adaptive integrator moves its outputs by its solver tolerance when its inputs move by
        less) or a discontinuity of the coupled map (a switching law: H(x) jumps across x).
        Accepted, counted and warned (finish)."""
        c_max = float(change.max()) if len(change) else 0.0
        if c_max < 0.5 * progress.best:
            progress.best, progress.since_best = c_max, 0
        else:
            progress.since_best += 1
        if not (progress.since_best >= STALL_ITERS and np.all(o_change <= 1.0) and np.all(
                np.abs(xt - x) <= STALL_REL * np.maximum(np.abs(xt), self.peak))):
            return False
        self._count_stall(c_max, int(np.argmax(change)))
        return True

    def _evaluate(self, t: float, h: float, x, o, first: int = 0):
        """One pass over the FMUs in order, from unit ``first`` on (the ones before it already
        stepped with the same inputs), from the states at t with the iterated values x, o;
        returns their new values."""
        out_region = self.out_region
        out_region[self.x_slots] = x
        out_region[self.o_slots] = o
        feed, io = self.feed, self.ex.io
        feed[:self.ex.layout.n_out_region] = out_region
        for u, ix in zip(self.ex.units[first:], self.idx_feed[first:]):
            io.set_inputs(u, t, source=feed, idx=ix)
            io.do_step(u, t, h)
            io.get_outputs(u, t + h)
            p = u.ports
            feed[p.out_start:p.out_start + p.n_real_out] = p.out_view
        return out_region[self.x_slots].copy(), out_region[self.o_slots].copy()


ORACLES = {"jacobi": PyJacobi, "multirate": PyMultirate, "gauss-seidel": PyGaussSeidel,
           "adaptive": PyAdaptive, "iterative": PyIterative}


def python_masters(monkeypatch) -> None:
    """Simulation.run and prepare build the oracle's class for the master names it has (ECCO has
    one implementation, its control in Python over C passes: it stays)."""
    from hydroleg.ssp import masters

    def create(name, **options):
        cls = masters.algorithm_class(name)
        return ORACLES.get(cls.name, cls)(**options)
    monkeypatch.setattr(_simulation, "create", create)
