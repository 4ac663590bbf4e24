"""Paper 000's support-phase force loop as a system: what the compensators do, and the
identified model the IMC systems carry."""

import numpy as np
import pytest

from hydroleg.ssp.tools.identify_imc import fit_integrator
from hydroleg.ssp.experiments.common import simulate
from hydroleg.ssp.experiments.support import F0, supports
from hydroleg.ssp.reader import read_ssv

from helpers import ROOT


def identify(extra):
    """The compensated plant u -> F, identified in closed loop under a slow IMC (as imc-identify)."""
    ov = {"force_ctrl.K_m": 5e5, "force_ctrl.tau_m": 0.5, "force_ctrl.lambda": 0.02,
          "ref_force.offset": F0, "ref_force.step_height": 200.0, "ref_force.step_time": 0.3,
          "ref_force.sine_amplitude": 150.0, "ref_force.sine_freq": 7.0, "ref_force.sine_start": 0.5, **extra}
    r = simulate("leg-support-imc", ov, 1.5, 2.5e-4, "gauss-seidel").result
    idx = np.searchsorted(r.time, np.arange(0.2, 1.5, 1e-3) - 1e-12)
    fits = [fit_integrator(r["force_ctrl.u"][idx], r["cyl_hip.F_hydraulic"][idx], 1e-3, d) for d in range(5)]
    return min(fits, key=lambda f: f["one_step_fit_pct"])


@pytest.fixture(scope="module")
def fits():
    return {(sup, kv): identify({**ov, "vc.k_v": kv}) for sup, ov in supports().items() for kv in (1.0, 0.0)}


def test_velocity_compensation_makes_the_plant_independent_of_the_support(fits):
    """With flow + velocity compensation the force loop is the same integrator on rigid ground
    and on the elastic pad (paper 000: the load's mass and stiffness no longer matter)."""
    a, b = fits[("rigid", 1.0)], fits[("elastic", 1.0)]
    assert a["Ki"] == pytest.approx(b["Ki"], rel=0.03)
    assert a["one_step_fit_pct"] < 25.0 and b["one_step_fit_pct"] < 25.0


def test_without_velocity_compensation_the_load_dynamics_show(fits):
    """k_v = 0: the motion flow is not supplied; the integrator model fits much worse."""
    for sup in supports():
        assert fits[(sup, 0.0)]["one_step_fit_pct"] > 1.5 * fits[(sup, 1.0)]["one_step_fit_pct"]
        assert fits[(sup, 0.0)]["Ki"] < 0.8 * fits[(sup, 1.0)]["Ki"]


def test_the_imc_systems_carry_the_identified_model(fits):
    for name in ("leg-support-imc", "leg-support-improved-imc"):
        p = read_ssv(ROOT / "ssp" / "systems" / name / "force_ctrl.ssv")
        assert p["K_m"] / p["tau_m"] == pytest.approx(fits[("rigid", 1.0)]["Ki"], rel=0.01)
