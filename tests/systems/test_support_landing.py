"""leg-support-phases lands (issue 17): for drops of 10, 20 and 40 mm the foot stays down after the
first touch-down, the ground force is the Hunt-Crossley law of the recorded penetration, and the
hip stops ringing after the hoist stops the body. And the diagnosis: without the knee's dynamic
pressure feedback, or with paper 001's knee valve, it bounces again."""
import numpy as np
import pytest

from hydroleg.ssp.experiments import support as S
from hydroleg.ssp.experiments.common import simulate

LEG = S.phases_leg()
W = (LEG["m_body"] + LEG["m_femur"] + LEG["m_tibia"]) * LEG["g"]
# paper 001's proportional knee valve and its PID's dead-band inverse (leg-support-pid)
PAPER001_KNEE = {"valve_knee.T_sol": 0.0016, "valve_knee.Kvf": 10000.0, "valve_knee.omega_mf": 231.5,
                 "valve_knee.zeta_mf": 0.7, "valve_knee.overlap_pos": 1e-4, "valve_knee.overlap_neg": 1.1e-4,
                 "pid_knee.u_db_pos": 1.0, "pid_knee.u_db_neg": 1.1}


def run(drop_mm: float, extra: dict | None = None, stop: float = 2.5):
    ov = {"leg.y_ground": S.drop_ground(LEG, drop_mm), **(extra or {})}
    return simulate("leg-support-phases", ov, stop, S.PHASES_STEP, "gauss-seidel").result


@pytest.fixture(scope="module")
def drops():
    return {h: run(h) for h in S.DROPS_MM}


def test_drop_ground_is_the_systems_own_for_20_mm():
    assert S.drop_ground(LEG, 20.0) == pytest.approx(LEG["y_ground"], abs=1e-12)


@pytest.mark.parametrize("h", S.DROPS_MM)
def test_the_leg_lands_and_stays_down(drops, h):
    m = S.landing_metrics(drops[h], LEG)
    assert m["contact_changes_after_touchdown"] <= 2.0, m
    assert m["in_contact_at_hoist_pull"] == 1.0
    # below a free fall of h under the hoist's net 0.1 W: the slider's damping (20 N s/m at
    # 0.2 m/s is 17 % of the net force) takes a few percent
    assert 0.85 < m["impact_velocity_m_s"] / np.sqrt(2 * 0.1 * LEG["g"] * h * 1e-3) < 1.0


@pytest.mark.parametrize("h", S.DROPS_MM)
def test_ground_force_is_the_contact_law_of_the_recorded_penetration(drops, h):
    """The peak within LAW_TOL_PCT, and every sample above 50 N within it too (the law of
    leg_mechanics.c, evaluated here on the recorded penetration and its central-difference rate)."""
    r = drops[h]
    m = S.landing_metrics(r, LEG)
    assert abs(m["peak_vs_contact_law_pct"]) <= S.LAW_TOL_PCT
    pen, F = np.asarray(r["leg.penetration"]), np.asarray(r["leg.F_ground"])
    law = S.hunt_crossley(LEG, pen, np.gradient(pen, r.time))
    w = F > 50.0
    assert w.sum() > 50
    assert np.max(np.abs(law[w] / F[w] - 1.0)) * 100.0 <= S.LAW_TOL_PCT
    # the peak grows with the drop (0.134 / 0.187 / 0.258 m/s)
    if h > S.DROPS_MM[0]:
        assert m["peak_ground_force_N"] > S.landing_metrics(drops[S.DROPS_MM[0]], LEG)["peak_ground_force_N"]


@pytest.mark.parametrize("h", S.DROPS_MM)
def test_hip_force_stops_ringing_after_the_hoist_stops_the_body(drops, h):
    m = S.ringing_after_stop(drops[h], LEG)
    assert m["hip_force_swing_at_stop_N"] > 300.0        # the stop is a real shock
    assert m["hip_ringing_after_stop_N"] < 0.1 * W
    # the knee: the stop's shock on its oil column rings at ~130 Hz (a hydraulic mode, not the
    # 8 kHz communication step) and is damped to under a tenth of its swing after 50 ms
    assert m["knee_force_swing_at_stop_N"] > 500.0 and 80.0 < m["knee_ringing_frequency_hz"] < 200.0
    assert m["knee_ringing_after_stop_N"] < 0.1 * m["knee_force_swing_at_stop_N"]


def test_hunt_crossley_copy_is_zero_outside_the_ground_and_never_pulls():
    assert S.hunt_crossley(LEG, [-1e-4, 0.0], [0.1, 0.1]).tolist() == [0.0, 0.0]
    assert float(S.hunt_crossley(LEG, 1e-4, -10.0)) == 0.0        # fast rebound: clipped, no pull
    d = LEG["d_ref_ground"]
    assert float(S.hunt_crossley(LEG, d, 0.0)) == pytest.approx(LEG["k_ground"] * d, rel=1e-12)


@pytest.mark.parametrize("extra", [{"knee_pf.enabled": False}, PAPER001_KNEE],
                         ids=["no_knee_pressure_feedback", "paper001_knee_valve"])
def test_without_the_fix_the_foot_bounces(extra):
    """The diagnosis: either part of the fix alone leaves the locked, undamped knee spring."""
    m = S.landing_metrics(run(20.0, extra, stop=1.5), LEG)
    assert m["contact_changes_after_touchdown"] > 6.0, m
