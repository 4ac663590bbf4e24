"""The master algorithms against small FMUs with exact solutions (tests/analytic_fmus.py).

Convergence orders.  Each FMU integrates its own ODE exactly over a macro step
with its input held (zero-order hold, ZOH), so the only error is the coupling
error.  Over one step of H the held input differs from the true one by
O(H) (u(t) - u(tau) ~ u' (tau - t)), which the FMU integrates over H: a
local error O(H^2) in the states, accumulated over T/H steps: global error
O(H), first order, for
  - jacobi (inputs held at their values at t),
  - gauss-seidel (the second FMU holds the first one's output at t + H: still
    a constant over the step, still O(H) per unit time),
  - multirate with every multiplier 1 (the same arithmetic as Jacobi),
  - iterative (inputs held at the converged values at t + H: the coupling of
    implicit Euler, again ZOH, first order; only the sign of the error differs).
No master here extrapolates the inputs, so none is of second order.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.linalg import expm

from analytic_fmus import build_all
from hydroleg.ssp.archive import open_ssp
from hydroleg.ssp.master import AlgebraicLoopError, CosimError, Simulation
from hydroleg.ssp.reader import read_ssd
from test_ssp_master import component, inline_binding, ssd, write_ssp

# x1' = -A1 x1 + B1 x2,  x2' = -A2 x2 + B2 x1 (s1, s2): a contracting coupled pair
# (logarithmic max-norm max(-A1 + |B1|, -A2 + |B2|) = -0.2 < 0), eigenvalues -1.25 +- 0.76i.
A1, B1, A2, B2 = 1.0, 0.8, 1.5, -0.8
X0 = np.array([1.0, 0.0])
T = 2.0
MATRIX = np.array([[-A1, B1], [B2, -A2]])
FIRST_ORDER_CONNS = [("u", "input", "Real"), ("y", "output", "Real")]


@pytest.fixture(scope="module")
def analytic_fmus(tmp_path_factory):
    return build_all(tmp_path_factory.mktemp("analytic_fmus"))


@pytest.fixture(scope="module")
def coupled(analytic_fmus, tmp_path_factory):
    comps = [component("s1", "resources/first_order.fmu", FIRST_ORDER_CONNS,
                       inline_binding({"a": A1, "b": B1, "y0": float(X0[0])})),
             component("s2", "resources/first_order.fmu", FIRST_ORDER_CONNS,
                       inline_binding({"a": A2, "b": B2, "y0": float(X0[1])}))]
    p = write_ssp(tmp_path_factory.mktemp("coupled") / "coupled.ssp",
                  ssd(comps, [("s1", "y", "s2", "u"), ("s2", "y", "s1", "u")], name="coupled"),
                  {"resources/first_order.fmu": analytic_fmus["first_order"]})
    with open_ssp(p) as folder:
        yield Simulation(read_ssd(folder))


def exact_coupled(t):
    return expm(MATRIX * t) @ X0


def global_error(res) -> float:
    x = np.array([res["s1.y"][-1], res["s2.y"][-1]])
    return float(np.max(np.abs(x - exact_coupled(res.time[-1]))))


def loglog_slope(hs, errs) -> float:
    return float(np.polyfit(np.log(hs), np.log(errs), 1)[0])


MASTER_KW = {"jacobi": {}, "gauss-seidel": {}, "multirate": {"multipliers": {"s1": 1, "s2": 1}},
             "iterative": {"rtol": 1e-13, "atol": 1e-15}}


@pytest.mark.parametrize("master", list(MASTER_KW))
def test_convergence_order_on_coupled_first_order_systems(coupled, master):
    """Global error at T against the matrix exponential, over four halvings of H: first order."""
    ns = [16, 32, 64, 128, 256]
    hs = [T / n for n in ns]
    errs = [global_error(coupled.run(T, h, master=master, **MASTER_KW[master])) for h in hs]
    slope = loglog_slope(hs, errs)
    print(f"{master}: H {hs[0]:g}..{hs[-1]:g}, error {errs[0]:.3e}..{errs[-1]:.3e}, slope {slope:.3f}")
    assert 0.8 < slope < 1.3, (master, slope, errs)
    assert errs[-1] < errs[0] / 8


def test_multirate_with_multipliers_one_is_jacobi_bit_for_bit(coupled):
    rj = coupled.run(T, T / 40, master="jacobi")
    rm = coupled.run(T, T / 40, master="multirate", multipliers={"s1": 1, "s2": 1})
    assert np.array_equal(rj.time, rm.time)
    assert np.array_equal(rj.data, rm.data)


def test_adaptive_meets_its_tolerance_with_rejections(coupled):
    """Local error of an accepted step (the two-half-step result) ~ |y_H - y_H/2|
    <= atol + rtol * peak (peak = max |x| = 1); the pair contracts in the max norm, so
    local errors do not grow afterwards: global error <= accepted * (atol + rtol)."""
    rtol, atol = 1e-4, 1e-6
    res = coupled.run(T, T / 4, master="adaptive", rtol=rtol, atol=atol)
    st = res.stats
    err = global_error(res)
    print(f"adaptive rtol {rtol:g}: {st}, global error {err:.3e}")
    assert st["master"] == "adaptive"
    assert st["rejected"] > 0 and st["forced"] == 0          # the first H = T/4 is far too large
    assert st["do_steps"] == 3 * 2 * (st["accepted"] + st["rejected"])
    assert st["h_min"] >= st["min_step"] and st["h_max"] <= T / 4
    assert err <= st["accepted"] * (atol + rtol * 1.0)
    np.testing.assert_allclose(res.time, np.linspace(0.0, T, 5))   # the output grid
    # every recorded point, not only T
    for i, t in enumerate(res.time):
        x = exact_coupled(t)
        assert abs(res["s1.y"][i] - x[0]) <= st["accepted"] * (atol + rtol)
    # Jacobi at the mean accepted step is no better; and tighter tolerance -> smaller error
    jac = coupled.run(T, T / st["accepted"] if st["accepted"] <= 4096 else T / 4096, master="jacobi")
    assert global_error(jac) > 0.5 * err
    # local error ~ H^2 <= tol gives H ~ tol^(1/2) and a global error ~ H ~ tol^(1/2):
    # tolerances / 100 -> error / 10
    tight = coupled.run(T, T / 4, master="adaptive", rtol=rtol / 100, atol=atol / 100, min_step=1e-6)
    err_tight = global_error(tight)
    print(f"adaptive rtol {rtol / 100:g}: {tight.stats}, global error {err_tight:.3e}")
    assert err_tight < err / 5 and tight.stats["accepted"] > 5 * st["accepted"]
    assert tight.stats["forced"] == 0
    # deterministic: the rollbacks leave nothing behind
    again = coupled.run(T, T / 4, master="adaptive", rtol=rtol, atol=atol)
    assert np.array_equal(again.data, res.data) and again.stats == st


def test_adaptive_options_are_checked(coupled):
    with pytest.raises(ValueError, match="max_step"):
        coupled.run(T, T / 4, master="adaptive", max_step=T)
    with pytest.raises(ValueError, match="min_step"):
        coupled.run(T, T / 4, master="adaptive", min_step=0.0)
    with pytest.raises(ValueError, match="adaptive"):
        coupled.run(T, T / 4, master="jacobi", min_step=1e-3)


def test_adaptive_coupling_option_is_checked(coupled):
    """coupling: the adaptive master's passes, "gauss-seidel" (default) or "jacobi"; refused
    for any other master, ECCO included (its steps are Jacobi's, as libcosim's)."""
    assert coupled.run(T, T / 4, master="adaptive").stats["coupling"] == "gauss-seidel"
    assert coupled.run(T, T / 4, master="adaptive", coupling="jacobi").stats["coupling"] == "jacobi"
    assert coupled.run(T, T / 4, master="adaptive", coupling="gs").stats["coupling"] == "gauss-seidel"
    with pytest.raises(ValueError, match="coupling must be one of"):
        coupled.run(T, T / 4, master="adaptive", coupling="newton")
    for master in ("jacobi", "gauss-seidel", "iterative", "ecco"):
        with pytest.raises(ValueError, match="coupling applies to the adaptive master"):
            coupled.run(T, T / 4, master=master, coupling="jacobi")


@pytest.mark.parametrize("coupling,fixed", [("gauss-seidel", "gauss-seidel"), ("jacobi", "jacobi")])
def test_adaptive_at_a_fixed_step_is_its_coupling_at_half_the_step(coupled, coupling, fixed):
    """min_step = max_step = H: every macro step accepted at H, its two half passes kept: the
    fixed-step master of the same coupling at H / 2 (Gauss-Seidel: in the same order, s1 first),
    to the last bits of the half-step times."""
    h = T / 40
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ad = coupled.run(T, h, master="adaptive", coupling=coupling, min_step=h, max_step=h)
    ref = coupled.run(T, h / 2, master=fixed)
    assert ad.stats["accepted"] == 40 and ad.stats["rejected"] == 0
    np.testing.assert_allclose(ad.data, ref.data[::2], rtol=1e-12, atol=1e-15)
    other = coupled.run(T, h / 2, master="jacobi" if fixed == "gauss-seidel" else "gauss-seidel")
    assert np.max(np.abs(other.data[::2] - ad.data)) > 1e-4


def test_adaptive_at_min_step_accepts_and_counts(coupled):
    """A tolerance no step >= min_step can meet: every step accepted at min_step, counted, warned."""
    with pytest.warns(RuntimeWarning, match="accepted at min_step"):
        res = coupled.run(0.5, 0.25, master="adaptive", rtol=1e-14, atol=1e-16, min_step=0.05)
    assert res.stats["forced"] == res.stats["accepted"] == 10
    assert res.stats["limiting"]


def _adaptive_error_both_ways(coupled, monkeypatch, parameters=None, fail_do_step=None, **options):
    """The CosimError of one adaptive run with the interval in C and through the Python oracle
    (tests/masters/oracle.py): (message, component, function, status, time, rows) of each.
    ``fail_do_step``: s1's fmi2DoStep call (counted from 1) that returns fmi2Error instead of
    stepping."""
    import ctypes
    from oracle import PyAdaptive, python_masters

    from hydroleg.ssp.masters import adaptive
    out = []

    def failing(initialize):
        def init(self, t0):   # s1's fmi2DoStep through a wrapper, for C and Python alike
            fns, calls = self.ex.units[0].instance.functions, [0]   # the binding's table (its pointers too)
            real = fns["do_step"]

            def do_step(c, t, h, new_step):
                calls[0] += 1
                return 3 if calls[0] == fail_do_step else real(c, t, h, new_step)
            fns["do_step"] = self._failing = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double,
                                                              ctypes.c_double, ctypes.c_int)(do_step)
            initialize(self, t0)
        return init
    if fail_do_step:
        monkeypatch.setattr(PyAdaptive, "initialize", failing(PyAdaptive.initialize))
        monkeypatch.setattr(adaptive.Adaptive, "initialize", failing(adaptive.Adaptive.initialize))
    coupled.set_parameters(parameters)
    try:
        for py in (False, True):
            if py:
                python_masters(monkeypatch)
            with pytest.raises(CosimError) as e, warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                coupled.run(1.0, 0.25, master="adaptive", **options)
            v = e.value
            out.append((str(v), v.component, v.function, v.status, v.time, len(v.result.time)))
    finally:
        coupled.set_parameters(None)
    return out


@pytest.mark.parametrize("coupling,what", [("jacobi", "inf at t=0.25"), ("gauss-seidel", "nan at t=0.25")])
def test_adaptive_non_finite_output_at_min_step_raises_the_same_error_each_way(coupled, monkeypatch, coupling,
                                                                                 what):
    """s1 unstable (x' = 2000 x): its output overflows; rejected down to min_step, where the
    run stops naming the output, in C as in Python (the first interval's steps are finite,
    forced at min_step).  With Gauss-Seidel passes s1's input (s2's output of this pass, which
    saw s1's) has the opposite sign of its state: their terms overflow to inf - inf, nan."""
    errs = _adaptive_error_both_ways(coupled, monkeypatch, {"s1.a": -2000.0, "s1.y0": 1e100}, min_step=0.05,
                                      coupling=coupling)
    assert errs[0] == errs[1], errs
    assert f"output s1.y is {what}" in errs[0][0] and errs[0][1] == "s1", errs[0]


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("call", [1, 2, 3, 8])
def test_adaptive_failing_fmi_call_raises_the_same_error_each_way(coupled, monkeypatch, call, coupling):
    """s1's fmi2DoStep returns fmi2Error in the big step, the first or the second half step of
    the first interval, or later: the same CosimError (and time) each way."""
    errs = _adaptive_error_both_ways(coupled, monkeypatch, fail_do_step=call, coupling=coupling)
    assert errs[0] == errs[1], errs
    assert errs[0][1:4] == ("s1", "fmi2DoStep", 3), errs[0]


# ------------------------------------------------------------ algebraic loop

FT_CONNS = [("x", "input", "Real"), ("y", "output", "Real")]
G1, R1, G2, R2 = 0.5, 1.0, -0.8, 2.0


@pytest.fixture(scope="module")
def algebraic(analytic_fmus, tmp_path_factory):
    comps = [component("ft1", "resources/ft.fmu", FT_CONNS, inline_binding({"g": G1, "r": R1})),
             component("ft2", "resources/ft.fmu", FT_CONNS, inline_binding({"g": G2, "r": R2})),
             component("lag", "resources/first_order.fmu", FIRST_ORDER_CONNS,
                       inline_binding({"a": 1.0, "b": 1.0}))]
    p = write_ssp(tmp_path_factory.mktemp("alg") / "alg.ssp",
                  ssd(comps, [("ft1", "y", "ft2", "x"), ("ft2", "y", "ft1", "x"),
                              ("ft2", "y", "lag", "u")], name="alg"),
                  {"resources/ft.fmu": analytic_fmus["feedthrough"],
                   "resources/first_order.fmu": analytic_fmus["first_order"]})
    with open_ssp(p) as folder:
        yield Simulation(read_ssd(folder))


def test_gauss_seidel_refuses_the_algebraic_loop_by_name(algebraic):
    assert algebraic.algebraic_loops() == [["ft1", "ft2"]]
    with pytest.raises(AlgebraicLoopError, match=r"'ft1' -> 'ft2' -> 'ft1'") as e:
        algebraic.run(1.0, 0.1, master="gauss-seidel")
    assert e.value.loops == [["ft1", "ft2"]]
    assert "lag" not in str(e.value)


def test_adaptive_on_an_algebraic_loop_takes_jacobi_passes_and_refuses_gauss_seidel(algebraic):
    """No Gauss-Seidel order exists: the default coupling is then Jacobi (as before the
    Gauss-Seidel passes), an explicit coupling="gauss-seidel" is refused naming the loop."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = algebraic.run(0.3, 0.1, master="adaptive")
        jac = algebraic.run(0.3, 0.1, master="adaptive", coupling="jacobi")
    assert res.stats["coupling"] == "jacobi" and np.array_equal(res.data, jac.data)
    with pytest.raises(AlgebraicLoopError, match=r"coupling gauss-seidel.*'ft1' -> 'ft2' -> 'ft1'"):
        algebraic.run(0.3, 0.1, master="adaptive", coupling="gauss-seidel")


def test_iterative_finds_the_algebraic_fixed_point(algebraic):
    y1 = (R1 + G1 * R2) / (1.0 - G1 * G2)
    y2 = G2 * y1 + R2
    res = algebraic.run(0.3, 0.1, master="iterative", rtol=1e-12, atol=1e-12, max_iterations=80)
    assert res["ft1.y"][1:] == pytest.approx(y1, rel=1e-10)
    assert res["ft2.y"][1:] == pytest.approx(y2, rel=1e-10)
    # Jacobi only approaches it over the steps (the loop gain |G1 G2| = 0.4 < 1)
    jac = algebraic.run(0.3, 0.1, master="jacobi")
    assert abs(jac["ft1.y"][1] - y1) > 1e-3


def test_iterative_accelerator_converges_where_plain_iteration_diverges(analytic_fmus, tmp_path):
    """ft1 <-> ft2 with loop gain G1 G2 = -3: plain fixed-point iteration multiplies the error
    by 3 per iteration (diverges); the IQN-ILS accelerator solves the linear loop exactly."""
    g1, r1, g2, r2 = 2.0, 1.0, -1.5, 0.5
    comps = [component("ft1", "resources/ft.fmu", FT_CONNS, inline_binding({"g": g1, "r": r1})),
             component("ft2", "resources/ft.fmu", FT_CONNS, inline_binding({"g": g2, "r": r2}))]
    p = write_ssp(tmp_path / "gain3.ssp", ssd(comps, [("ft1", "y", "ft2", "x"), ("ft2", "y", "ft1", "x")],
                                               name="gain3"),
                  {"resources/ft.fmu": analytic_fmus["feedthrough"]})
    y1 = (r1 + g1 * r2) / (1.0 - g1 * g2)
    with open_ssp(p) as folder:
        res = Simulation(read_ssd(folder)).run(0.3, 0.1, master="iterative", rtol=1e-12, atol=1e-12)
    assert abs(g1 * g2) > 1
    assert res["ft1.y"][1:] == pytest.approx(y1, rel=1e-10)
    assert res["ft2.y"][1:] == pytest.approx(g2 * y1 + r2, rel=1e-10)
    assert res.stats["max_iterations_used"] <= 6, res.stats


def _coupled_with(analytic_fmus, path, delay_lines):
    comps = [component("s1", "resources/first_order.fmu", FIRST_ORDER_CONNS,
                       inline_binding({"a": A1, "b": B1, "y0": float(X0[0])})),
             component("s2", "resources/first_order.fmu", FIRST_ORDER_CONNS,
                       inline_binding({"a": A2, "b": B2, "y0": float(X0[1])}))]
    conns = [("s1", "y", "s2", "u"), ("s2", "y", "s1", "u")]
    conns = [c + ("delay-line",) if c[0] in delay_lines else c for c in conns]
    return write_ssp(path, ssd(comps, conns, name="coupled"),
                     {"resources/first_order.fmu": analytic_fmus["first_order"]})


def test_iterative_holds_delay_lines_at_the_step_start(analytic_fmus, tmp_path):
    """Connections annotated org.hydroleg.delay-line carry the value of the start of the step:
    every connection a delay line -> nothing is iterated, Jacobi bit for bit; only s1 -> s2 a
    delay line -> s2 sees s1(t), s1 sees s2(t + H): Gauss-Seidel in the order s2, s1."""
    with open_ssp(_coupled_with(analytic_fmus, tmp_path / "all.ssp", {"s1", "s2"})) as folder:
        sim = Simulation(read_ssd(folder))
        assert [c.delay_line for c in sim.system.connections] == [True, True]
        it = sim.run(T, T / 40, master="iterative")
        jac = sim.run(T, T / 40, master="jacobi")
    assert np.array_equal(it.data, jac.data)
    assert it.stats["iterations"] == 40 and it.stats["delay_lines"] == 2 and it.stats["iterated_signals"] == 0
    with open_ssp(_coupled_with(analytic_fmus, tmp_path / "one.ssp", {"s1"})) as folder:
        sim = Simulation(read_ssd(folder))
        it = sim.run(T, T / 40, master="iterative", rtol=1e-13, atol=1e-15)
        gs = sim.run(T, T / 40, master="gauss-seidel", order=["s2", "s1"])
        gs_other = sim.run(T, T / 40, master="gauss-seidel", order=["s1", "s2"])
        plain = sim.run(T, T / 40, master="iterative", rtol=1e-13, atol=1e-15, order=["s2", "s1"])
    np.testing.assert_allclose(it.data, gs.data, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(plain.data, gs.data, rtol=1e-12, atol=1e-14)   # the order does not matter
    assert np.max(np.abs(gs_other.data - gs.data)) > 1e-4                     # (it would for Gauss-Seidel)


def test_gauss_seidel_feeds_delay_lines_their_step_start_value(analytic_fmus, tmp_path):
    """Gauss-Seidel gives a delay line (a transmission line whose delay is the step) the value of
    the start of the step, as Jacobi: both connections delay lines -> Jacobi bit for bit in either
    order (in the C loop and in the Python loop alike, tests/test_fast_path.py); only s1 -> s2 ->
    s2 sees s1(t) whatever the order, so the order s1, s2 is Jacobi too."""
    with open_ssp(_coupled_with(analytic_fmus, tmp_path / "all.ssp", {"s1", "s2"})) as folder:
        sim = Simulation(read_ssd(folder))
        jac = sim.run(T, T / 40, master="jacobi")
        for order in (["s1", "s2"], ["s2", "s1"]):
            assert np.array_equal(sim.run(T, T / 40, master="gauss-seidel", order=order).data, jac.data), order
    with open_ssp(_coupled_with(analytic_fmus, tmp_path / "one.ssp", {"s1"})) as folder:
        sim = Simulation(read_ssd(folder))
        jac = sim.run(T, T / 40, master="jacobi")
        assert np.array_equal(sim.run(T, T / 40, master="gauss-seidel", order=["s1", "s2"]).data, jac.data)
        assert not np.array_equal(sim.run(T, T / 40, master="gauss-seidel", order=["s2", "s1"]).data, jac.data)


def test_gauss_seidel_breaks_a_cycle_where_nothing_feeds_through(analytic_fmus, tmp_path):
    """lag -> ft1 -> ft2 -> lag, listed ft2, ft1, lag: not an algebraic loop (lag has no
    feedthrough); the cycle is broken before lag, so ft1 and ft2 see this step's values."""
    comps = [component("ft2", "resources/ft.fmu", FT_CONNS, inline_binding({"g": 2.0, "r": 0.0})),
             component("ft1", "resources/ft.fmu", FT_CONNS, inline_binding({"g": 3.0, "r": 0.0})),
             component("lag", "resources/first_order.fmu", FIRST_ORDER_CONNS,
                       inline_binding({"a": 1.0, "b": 0.0, "y0": 1.0}))]
    p = write_ssp(tmp_path / "chain.ssp",
                  ssd(comps, [("lag", "y", "ft1", "x"), ("ft1", "y", "ft2", "x"), ("ft2", "y", "lag", "u")],
                      name="chain"),
                  {"resources/ft.fmu": analytic_fmus["feedthrough"],
                   "resources/first_order.fmu": analytic_fmus["first_order"]})
    with open_ssp(p) as folder:
        sim = Simulation(read_ssd(folder))
        assert sim.algebraic_loops() == []
        assert sim.topological_order() == ["lag", "ft1", "ft2"]
        res = sim.run(0.3, 0.1, master="gauss-seidel")
    # b = 0: lag decays exactly, ft2 = 2 * 3 * lag at every point
    np.testing.assert_allclose(res["lag.y"], np.exp(-res.time), rtol=1e-12)
    np.testing.assert_allclose(res["ft2.y"][1:], 6.0 * res["lag.y"][1:], rtol=1e-12)


def test_no_algebraic_loop_in_our_systems():
    from hydroleg.ssp import packing
    for name in packing.names():
        with open_ssp(packing.ssp_path(name)) as folder:
            sim = Simulation(read_ssd(folder))
            assert sim.algebraic_loops() == [], name


# --------------------------------------------------------------- stiff spring

K_SPRING, C_DAMP, X_START = 4.0e3, 20.0, 1e-2
MASS_CONNS = [("F", "input", "Real"), ("x", "output", "Real"), ("v", "output", "Real")]
SPRING_CONNS = [("x", "input", "Real"), ("v", "input", "Real"), ("F", "output", "Real")]


@pytest.fixture(scope="module")
def spring(analytic_fmus, tmp_path_factory):
    comps = [component("mass", "resources/mass.fmu", MASS_CONNS, inline_binding({"m": 1.0, "x0": X_START})),
             component("spring", "resources/spring.fmu", SPRING_CONNS,
                       inline_binding({"k": K_SPRING, "c": C_DAMP}))]
    p = write_ssp(tmp_path_factory.mktemp("spring") / "spring.ssp",
                  ssd(comps, [("mass", "x", "spring", "x"), ("mass", "v", "spring", "v"),
                              ("spring", "F", "mass", "F")], name="spring"),
                  {"resources/mass.fmu": analytic_fmus["mass"], "resources/spring.fmu": analytic_fmus["spring"]})
    with open_ssp(p) as folder:
        yield Simulation(read_ssd(folder))


def exact_spring(t):
    """x'' + c x' + k x = 0 (m = 1), x(0) = X_START, v(0) = 0: under-damped."""
    zeta_w = C_DAMP / 2.0
    wd = math.sqrt(K_SPRING - zeta_w ** 2)
    return X_START * np.exp(-zeta_w * t) * (np.cos(wd * t) + zeta_w / wd * np.sin(wd * t))


@pytest.mark.filterwarnings("ignore:adaptive master:RuntimeWarning")
def test_stiff_spring_jacobi_blows_up_iterative_and_adaptive_do_not(spring):
    """omega = 63 rad/s, H = 10 ms (omega H = 0.63): the one-step delay of the spring force
    in Jacobi feeds energy in faster than the damper (c/2 = 10 1/s) takes it out."""
    h = 1e-2
    try:
        r = spring.run(20.0, h, master="jacobi")
        blown = np.max(np.abs(r["mass.x"])) > 1e6 * X_START
    except CosimError as e:   # overflow: the master names the non-finite output
        blown = "is inf" in str(e) or "is nan" in str(e)
    assert blown
    it = spring.run(1.0, h, master="iterative", rtol=1e-10, atol=1e-12, max_iterations=80)
    assert np.all(np.isfinite(it.data)) and abs(it["mass.x"][-1]) < 0.1 * X_START   # decays
    ad = spring.run(1.0, h, master="adaptive", rtol=1e-3, atol=1e-6)
    assert np.all(np.isfinite(ad.data))
    err = np.max(np.abs(ad["mass.x"] - exact_spring(ad.time)))
    print(f"stiff spring, adaptive: {ad.stats}; max |x - exact| = {err:.3e} (x0 = {X_START})")
    assert err < 0.05 * X_START
    assert ad.stats["rejected"] > 0 and ad.stats["h_min"] < h / 10


# ------------------------------------------------------------------ rollback

def _raw_roundtrip(fmu_path, inputs, params, h, n=5):
    """get state, step n times, set state, step n times again (through the binding the masters
    use): identical outputs."""
    import ctypes
    import shutil

    from fmpy import extract, read_model_description
    from hydroleg.ssp import binding

    md = read_model_description(str(fmu_path))
    d = extract(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}

    def one(name):
        return (binding.ValueReference * 1)(vr[name])

    def real(x):
        return (ctypes.c_double * 1)(x)
    try:
        inst = binding.load(d, md, "rt")
        assert inst.instantiate() == 0
        assert inst.enter_initialization_mode(0.0) == 0
        for k, v in params.items():
            assert inst.set_real(one(k), real(v)) == 0
        assert inst.exit_initialization_mode() == 0
        outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        out_vr = (binding.ValueReference * len(outs))(*[vr[o] for o in outs])
        t = 0.0
        for k, v in inputs.items():
            inst.set_real(one(k), real(v))
        for _ in range(3):       # leave the initial point
            assert inst.do_step(t, h) == 0
            t += h
        state = ctypes.c_void_p()
        assert inst.get_state(state) == 0
        t_saved = t

        def run(t):
            rows = []
            for i in range(n):
                for k, v in inputs.items():
                    inst.set_real(one(k), real(v * (1 + 0.1 * i)))
                assert inst.do_step(t, h) == 0
                t += h
                buf = (ctypes.c_double * len(outs))()
                assert inst.get_real(out_vr, buf) == 0
                rows.append(list(buf))
            return np.array(rows)

        first = run(t_saved)
        assert inst.set_state(state) == 0
        second = run(t_saved)
        assert inst.free_state(state) == 0 and not state
        inst.terminate()
        inst.free_instance()
        inst.unload()
        return outs, first, second
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.mark.parametrize("key, inputs, params", [
    ("first_order", {"u": 0.7}, {"a": 2.0, "b": 1.5, "y0": 0.3}),
    ("mass", {"F": 3.0}, {"m": 2.0, "x0": 0.1}),
    ("spring", {"x": 0.2, "v": -1.0}, {"k": 10.0, "c": 0.5}),
])
def test_rollback_restores_bit_for_bit_test_fmus(analytic_fmus, key, inputs, params):
    outs, first, second = _raw_roundtrip(analytic_fmus[key], inputs, params, 0.01)
    assert np.array_equal(first, second), key
    assert np.ptp(first, axis=0).max() > 0   # something moved


@pytest.mark.parametrize("model, inputs, h", [
    ("VariableLoadHDU", {"u": 0.5}, 1e-3),       # the stiff C core with its integrator step in the state
    ("ForceController", {"F_ref": 500.0, "F_meas": 100.0}, 2.5e-4),   # sampled, between samples too
    ("AsymmetricCylinder", {"qA": 1e-5, "qB": -1e-5, "x_piston": 0.01, "v_piston": 0.01}, 2.5e-4),
])
def test_rollback_restores_bit_for_bit_hydroleg_fmus(built, model, inputs, h):
    outs, first, second = _raw_roundtrip(built / f"{model}.fmu", inputs, {}, h, n=8)
    assert np.array_equal(first, second), model
    assert np.ptp(first, axis=0).max() > 0


@pytest.mark.parametrize("jump,accepted", [(0.1, True), (10.0, False)])
def test_iterative_accepts_a_stalled_switch_within_1e3_of_the_signal_else_raises(analytic_fmus, tmp_path,
                                                                                 monkeypatch, jump, accepted):
    """ft (y = x) <-> switch (y = 1000 - jump sign(x - 1000)): no fixed point, the map jumps by
    2 jump across x = 1000.  The iteration closes in on 1000 and stalls with |H(x) - x| = jump:
    accepted (counted, warned) when that is within 1e-3 of the signal (1 here), raised otherwise."""
    comps = [component("ft", "resources/ft.fmu", FT_CONNS, inline_binding({"g": 1.0, "r": 0.0})),
             component("sw", "resources/sw.fmu", FT_CONNS,
                       inline_binding({"base": 1000.0, "jump": jump, "centre": 1000.0}))]
    p = write_ssp(tmp_path / "switch.ssp", ssd(comps, [("ft", "y", "sw", "x"), ("sw", "y", "ft", "x")],
                                                 name="switch"),
                  {"resources/ft.fmu": analytic_fmus["feedthrough"], "resources/sw.fmu": analytic_fmus["switch"]})
    with open_ssp(p) as folder:
        sim = Simulation(read_ssd(folder))
        if accepted:
            with pytest.warns(RuntimeWarning, match="iteration stalled"):
                res = sim.run(0.3, 0.1, master="iterative")
            assert res.stats["stalled"] == 3 and set(res.stats["stalled_on"]) <= {"ft.y", "sw.y"}, res.stats
            assert res["ft.y"][1:] == pytest.approx(1000.0, abs=jump * 1.01)
            # the step in C (hl_iterate_step) stalls as the Python reference does, bit for bit
            from oracle import python_masters
            python_masters(monkeypatch)
            with pytest.warns(RuntimeWarning, match="iteration stalled"):
                ref = sim.run(0.3, 0.1, master="iterative")
            assert np.array_equal(res.data, ref.data) and res.stats == ref.stats, (res.stats, ref.stats)
        else:
            with pytest.raises(CosimError, match="no fixed point after 30 iterations"):
                sim.run(0.3, 0.1, master="iterative")
