"""Every master on every SSP system under ssp/systems (built into build/ssp).

Each run is short (50 ms, with the references moved to t = 0 where the system
would otherwise sit still) at 0.25 ms, and is compared with Jacobi at the same
communication step.  The masters differ from Jacobi by their coupling error,
first order in the step (tests/test_masters_analytic.py): measured at 0.25 ms
the largest NRMSE of any output of the HDU systems is 1-4 % (at 1 ms it is
15-17 %, in the controller's error voltage during the force step), hence 6 %.
For the leg systems the check is on the joint angles (NRMSE against Jacobi
measured <= 1.5 % Gauss-Seidel, <= 0.7 % adaptive, hence 3 %); the flows of
the transmission lines differ by up to 20-30 % between masters: the lines are
sized for a delay of one communication step (Zc = beta T / V) and react to
anything that changes what arrives within a step.

Transmission lines and the adaptive master: a line whose delay is the
communication step would change its delay with every step (and no longer match
its Zc; measured on leg-position, 50 ms: 54759 steps down to 7e-8 s, 14 s wall).
The adaptive master therefore gives every line the fixed delay T_line = max_step
(ssp.masters.adaptive.line_delays; the components keep the waves they received,
components/common/hl_line.h) and adapts the step in [T_line / 16, T_line].  Checked
here: it adapts on every leg system and stays within the same tolerance of Jacobi;
and with min_step = max_step = step it is, on the ten-FMU systems, the master of its
coupling (Gauss-Seidel, the default, or Jacobi) at step / 2 with the same fixed-delay
lines to the last bits of the step times (a check of the rollback over all their FMUs,
line histories included).

The iterative master runs them too: the SSDs mark the valve <-> cylinder line
connections as delay lines (annotation org.hydroleg.delay-line), which it feeds
their value at the start of the step, as Jacobi does (the line delay), and
iterates only the other couplings (cylinder <-> leg, sensors, controllers) with
the IQN-ILS accelerator, which converges where plain fixed-point iteration
does not (cylinder friction slope x h / knee mass ~ 1.1).  Measured at 0.25 ms,
50 ms: joint-angle NRMSE against Jacobi 0.4-0.8 % on leg-position(-lqr, -fl),
hence 1.5 % for it; on the support rigs within 0.005 deg; 4-6 iterations a
step on average, at most 12 (30 allowed).
"""
from __future__ import annotations

import numpy as np
import pytest

from hydroleg.ssp import packing
from hydroleg.ssp.archive import open_ssp
from hydroleg.ssp.master import MASTERS, Simulation
from hydroleg.ssp.reader import read_ssd

STOP, STEP = 0.05, 2.5e-4
MOVE = {  # overrides that make the system move within STOP
    "hdu-variable-load": {"reference.ramp_start": 0.0, "reference.ramp_duration": 0.05},
    "leg-position": {"ref_hip.step_time": 0.0, "ref_knee.step_time": 0.0},
    "leg-position-lqr": {"ref_hip.step_time": 0.0, "ref_knee.step_time": 0.0},
    "leg-position-fl": {"ref_hip.step_time": 0.0, "ref_knee.step_time": 0.0},
}
HDU_TOL, LEG_TOL, LEG_TOL_ITERATIVE = 0.06, 0.03, 0.015


def tlm_system(name: str) -> bool:
    return name.startswith("leg-")   # every leg system couples valves and cylinders by TLM lines


def nrmse(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)) / np.ptp(b))


def output_columns(sim: Simulation, result) -> list[str]:
    cols = []
    for c in result.columns:
        comp, var = c.split(".", 1)
        if sim.system.component(comp).connector(var).kind == "output":
            cols.append(c)
    return cols


def test_every_master_is_tested():
    assert set(MASTERS) == {"jacobi", "gauss-seidel", "multirate", "iterative", "adaptive"}


@pytest.mark.filterwarnings("ignore:adaptive master:RuntimeWarning")
@pytest.mark.parametrize("name", packing.names())
def test_all_masters_run_every_system(built, name):
    with open_ssp(packing.ssp_path(name)) as folder:
        sim = Simulation(read_ssd(folder), parameters=MOVE.get(name, {}))
        ref = sim.run(STOP, STEP, master="jacobi")
        outs = output_columns(sim, ref)
        moving = [c for c in outs if np.ptp(ref[c]) > 1e-9 * max(1.0, np.max(np.abs(ref[c])))]
        assert moving, f"{name}: nothing moves in {STOP} s"
        for master in MASTERS:
            if master == "jacobi":
                continue
            res = sim.run(STOP, STEP, master=master)
            assert np.array_equal(res.time, ref.time), (name, master)
            assert np.all(np.isfinite(res.data)), (name, master)
            if master == "multirate":
                # HDU systems annotate no multiplier (= Jacobi); the leg's sampled parts have
                # N = 4 at their 1 ms sample time: the same outputs bit for bit (an input
                # records what was last set, which for a component not due is older)
                for c in outs:
                    assert np.array_equal(res[c], ref[c]), (name, c)
            if name.startswith("leg-support"):
                # the rig starts on (or drops onto) stiff ground: the first 50 ms are a contact
                # transient whose timing each master resolves differently (forces differ by up to
                # 20 % of their range); the pose must agree: joint angles within 0.2 deg
                errs = {q: float(np.max(np.abs(res[q] - ref[q]))) for q in ("leg.q_hip", "leg.q_knee")}
                tol = np.radians(0.2)
            elif tlm_system(name):
                errs = {q: nrmse(res[q], ref[q]) for q in ("leg.q_hip", "leg.q_knee")}
                tol = LEG_TOL_ITERATIVE if master == "iterative" else LEG_TOL
            else:
                errs = {c: nrmse(res[c], ref[c]) for c in moving}
                tol = HDU_TOL
            worst = max(errs, key=errs.get)
            print(f"{name} {master}: worst NRMSE vs jacobi {errs[worst]:.3g} ({worst})"
                  + (f"; {res.stats}" if master in ("adaptive", "iterative") else ""))
            assert errs[worst] <= tol, (name, master, worst, errs[worst])
            if master == "adaptive" and tlm_system(name):
                # the lines got the fixed delay max_step = STEP, and the step adapted below it
                assert res.stats["line_delay"] == STEP and res.stats["min_step"] == STEP / 16, res.stats
                assert res.stats["accepted"] > round(STOP / STEP) and res.stats["h_min"] < STEP, res.stats
                # at a fixed step: the same arithmetic as its coupling's master (Gauss-Seidel, the
                # default, or Jacobi) at STEP / 2 with lines of delay STEP but for the times (t + H/2
                # against (2k + 1) STEP / 2: last-bit differences, which enter the lines'
                # interpolation weights; largest 1.4e-7, the ground force of leg-support-pid on its
                # 2e7 N/m ground, with Jacobi)
                lines = {f"{c.name}.T_line": STEP for c in sim.system.components if c.parameter_values.get("tlm")}
                with_lines = Simulation(sim.system, parameters={**MOVE.get(name, {}), **lines})
                # the rig standing at rest from its steady start (issue 25): the cylinders' seal friction
                # (slope F_s / v_tanh = 9e4 N s/m at v = 0) rings across the rod coupling and amplifies
                # those last-bit differences to 5.3e-6 (leg-support-improved-imc's ground force)
                dev_tol = 1e-5 if name.startswith("leg-support") else 1e-6
                for coupling in ("gauss-seidel", "jacobi"):
                    fixed = sim.run(STOP, STEP, master="adaptive", min_step=STEP, max_step=STEP, coupling=coupling)
                    half = with_lines.run(STOP, STEP / 2, master=coupling)
                    for c in moving:
                        dev = np.max(np.abs(fixed[c] - half[c][::2])) / max(np.ptp(half[c][::2]), 1e-300)
                        assert dev < dev_tol, (name, coupling, c, dev)
            elif master == "adaptive":
                assert res.stats["accepted"] >= round(STOP / STEP)
                # no crawl at min_step: the jumps of the sampled controller's output that the
                # compensator passes on within a step are accepted as "stalled" (hdu-compensation)
                assert res.stats["forced"] == 0, res.stats
            if master == "iterative":
                # converged at every step (else it raises), with the line connections held
                assert res.stats["accepted"] == round(STOP / STEP)
                assert res.stats["max_iterations_used"] < res.stats["max_iterations"], res.stats
                assert res.stats["delay_lines"] == (16 if tlm_system(name) else 0), res.stats


def _cli(*args):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "hydroleg.ssp.cli", *args], capture_output=True, text=True, timeout=300)


def test_cli_adaptive_writes_the_output_grid(built, tmp_path):
    from hydroleg.ssp.recorder import read_csv
    out = tmp_path / "adaptive.csv"
    p = _cli("simulate", str(packing.ssp_path("hdu-step")), "--stop", "0.05", "--step", "1e-3",
             "--master", "adaptive", "--rtol", "1e-3", "--atol", "1e-6", "--min-step", "1e-6",
             "--max-step", "1e-3", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "adaptive:" in p.stdout and "accepted" in p.stdout
    res = read_csv(out)
    np.testing.assert_allclose(res.time, np.arange(51) * 1e-3, atol=1e-15)
    assert np.all(np.isfinite(res.data)) and "hdu.F_out" in res.columns
    # options that the master does not use are bad usage
    p = _cli("simulate", str(packing.ssp_path("hdu-step")), "--stop", "0.01", "--step", "1e-3",
             "--min-step", "1e-5")
    assert p.returncode == 2 and "--min-step" in p.stderr
    p = _cli("simulate", str(packing.ssp_path("hdu-step")), "--stop", "0.01", "--step", "1e-3",
             "--master", "adaptive", "--max-step", "2e-3")
    assert p.returncode == 2 and "max_step" in p.stderr
    p = _cli("run", "--help")
    assert "adaptive" in p.stdout and "--max-step" in p.stdout and "--coupling" in p.stdout
    # the passes: Gauss-Seidel by default, Jacobi on request; --coupling is the adaptive master's only
    p = _cli("simulate", str(packing.ssp_path("hdu-step")), "--stop", "0.01", "--step", "1e-3",
             "--master", "adaptive")
    assert p.returncode == 0 and "gauss-seidel passes" in p.stdout, p.stdout + p.stderr
    p = _cli("simulate", str(packing.ssp_path("hdu-step")), "--stop", "0.01", "--step", "1e-3",
             "--master", "adaptive", "--coupling", "jacobi")
    assert p.returncode == 0 and "jacobi passes" in p.stdout, p.stdout + p.stderr
    for master in ("jacobi", "ecco"):
        p = _cli("simulate", str(packing.ssp_path("hdu-step")), "--stop", "0.01", "--step", "1e-3",
                 "--master", master, "--coupling", "jacobi")
        assert p.returncode == 2 and "--coupling" in p.stderr, (master, p.stderr)


@pytest.mark.parametrize("coupling,rtol", [("gauss-seidel", 1e-6), ("jacobi", None)])
def test_adaptive_samples_the_controller_at_grid_points_with_fresh_inputs(built, coupling, rtol):
    """The grid (multiples of --step = the controller's Ts) is always a communication
    point: the error the controller samples at t_k is K_F (F_ref - F_out) of the outputs
    at t_k exactly, although the steps in between adapt (down to tens of us here; with
    Gauss-Seidel passes at rtol 1e-6: at the default 1e-3 every 1 ms step is accepted)."""
    with open_ssp(packing.ssp_path("hdu-step")) as folder:
        sim = Simulation(read_ssd(folder))
        res = sim.run(0.1, 1e-3, master="adaptive", coupling=coupling, rtol=rtol)
    k_f = 7.7e-4   # ForceController.toml default, not overridden by hdu-step's controller.ssv
    sampled = res["controller.e_V"][1:]
    expect = k_f * (res["reference.y"][:-1] - res["hdu.F_out"][:-1])
    np.testing.assert_allclose(sampled, expect, rtol=1e-12, atol=1e-15)
    assert res.stats["h_min"] < 1e-4 and np.ptp(res["hdu.F_out"]) > 100.0


LINE_PORTS = {("ServoValve", "AsymmetricCylinder"): {"qA", "qB", "pA_port", "pB_port"},
              ("AsymmetricCylinder", "ServoValve"): {"pA", "pB", "qA_line", "qB_line"}}


@pytest.mark.parametrize("name", packing.names())
def test_delay_lines_are_the_tlm_connections(built, name):
    """The SSD's org.hydroleg.delay-line connections are exactly the valve <-> cylinder line
    ports of the components with tlm = true (what the iterative master must not iterate)."""
    with open_ssp(packing.ssp_path(name)) as folder:
        system = read_ssd(folder)
        model = {c.name: c.source.rsplit("/", 1)[-1].removesuffix(".fmu") for c in system.components}
        tlm = {c.name for c in system.components if c.parameter_values.get("tlm")}
        expect = {str(c) for c in system.connections
                  if c.start_connector in LINE_PORTS.get((model[c.start_element], model[c.end_element]), ())
                  and c.start_connector == c.end_connector and {c.start_element, c.end_element} <= tlm}
        marked = {str(c) for c in system.connections if c.delay_line}
    assert marked == expect
    assert bool(marked) == tlm_system(name)


@pytest.mark.parametrize("name", ["hdu-step", "hdu-compensation", "hdu-variable-load"])
def test_iterative_samples_the_controllers_at_the_start_of_the_step(built, name):
    """A sampled component (org.hydroleg.sampled) samples at t under the iterative master too:
    in the HDU systems every loop passes through the sampled controller (and compensator), so
    nothing is left to iterate and iterative is Gauss-Seidel (same order, sampled first) bit for
    bit, over the systems' own scenarios (hdu-variable-load's ramp from 0.1 s)."""
    with open_ssp(packing.ssp_path(name)) as folder:
        sim = Simulation(read_ssd(folder))
        it = sim.run(0.3, 1e-3, master="iterative")
        gs = sim.run(0.3, 1e-3, master="gauss-seidel")
    assert it.stats["iterated_signals"] == 0 and it.stats["sampled_held"] >= 1, it.stats
    assert it.stats["max_iterations_used"] == 1 and it.stats["stalled"] == 0, it.stats
    assert np.array_equal(it.data, gs.data)


def test_repeated_runs_do_not_map_the_fmu_libraries_again(built):
    """Every run used to extract its FMUs to a fresh folder, so each FMU instance mapped the shim,
    pythonfmu's library (never unloaded) and its C core anew: about 18 mappings per FMU and run,
    and a long process (this test suite) ran into the kernel's 65530 ("failed to map segment from
    shared object").  The extraction is now kept per content: after the first run the count of
    mappings stays where it is."""
    def n_maps():
        with open("/proc/self/maps") as f:
            return sum(1 for _ in f)
    with open_ssp(packing.ssp_path("leg-position")) as folder:
        sim = Simulation(read_ssd(folder))
        sim.run(0.005, STEP, master="jacobi")
        before = n_maps()
        for _ in range(5):
            sim.run(0.005, STEP, master="jacobi")
    assert n_maps() - before < 20, (before, n_maps())
