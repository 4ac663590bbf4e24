"""leg-support-phases: paper 000's rig through swing, touch-down, support and lift-off (README.md).

The body hangs on a hoist (leg.F_body), is lowered until the foot lands, stands, and is lifted
again; the hip is position controlled (PID) in swing and force controlled (IMC, velocity and flow
compensation) in support, blended by ModeSwitch on the foot contact; the knee holds its angle by
PID.  Both joints have servo valves and dynamic pressure feedback (issue 17, README.md).  The
shared parts are ssp/systems/leg_parts.py.  The source of this folder's SystemStructure.ssd and
.ssv files (hydroleg.ssp.builder); after an edit, `python -m hydroleg.ssp.builder regenerate
leg-support-phases` rewrites them.
"""
from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.systems import leg_parts as parts

DESCRIPTION = ("Paper 000's rig through swing, touch-down, support and lift-off: the body hangs on a hoist (F_body), "
               "is lowered until the foot lands, stands, and is lifted again; the hip is position controlled (PID) in "
               "swing and force controlled (IMC, velocity and flow compensation) in support, blended by ModeSwitch on "
               "the foot contact; the knee holds its angle by PID")
F0 = 0.0   # hip force reference in support [N]: 0 (the hip carries no torque; the knee and the ground the rest)
# components/leg_mechanics/support_rigid.ssv with the pose of leg-position (30 / -60 deg, the foot
# 0.5196 m straight below the hip) and the ground 20 mm below the foot; Hunt-Crossley contact (no
# force jump at touch-down); d_slider_stop 6e4 N s/m (1.96 of critical on 23.5 kg: a shock
# absorber, issue 17) so that the body the hoist pulls into the upper stop at 0.77 m/s stays there
# instead of rebounding for a second hit.
RIG = {**parts.SUPPORT_RIGID, "hunt_crossley": True, "d_slider_stop": 60000.0, "y_ground": parts.ground(0.02)}
PF = ["u_in", "F_meas", "u_out", "u_c", "q_c", "Kq"]


def pressure_feedback(b: SystemBuilder, joint: str, K_D: float) -> None:
    """<joint>_pf: dynamic pressure feedback (issue 17): LoadCompensator with rigid_load (G3 = 0),
    so q_c = -Ap s F / (B_pD s + K_D), a high-passed force feedback: above K_D / B_pD the joint
    yields to force changes as a piston damper B_pD; valve constants those of the servo valve."""
    servo = parts.SERVO_VALVE
    b.component(f"{joint}_pf", "LoadCompensator", {
        "rigid_load": True, "B_pD": 50000.0, "K_D": K_D,
        "Ap": 2.0106193e-4,        # the cylinder's piston area pi/4 (16 mm)^2, to 8 digits [m2]
        "Ka": servo["Ka"], "Kxv": servo["Kxv"], "Kd": servo["Kd"], "Ts": parts.TS,
    }, sampled=True, connectors=PF)


def system() -> SystemBuilder:
    b = parts.builder("leg-support-phases", DESCRIPTION)
    parts.force_reference(b, F0)
    parts.joint_reference(b, "knee")                # hold the start pose
    parts.feedback_filter(b)
    # the knee PID [V/rad, V/(rad s), V s/rad] without the dead-band inverse: the knee valve here is
    # the critically lapped servo valve
    parts.joint_pid(b, "knee", Kp=3.3, Ki=2.0, Kd=0.0, dead_band=parts.NO_DEAD_BAND, steady=False)
    # support: the compensated IMC force loop of leg-support-imc
    parts.compensated_force_controller(b, "IMC", {"K_m": 11050000.0, "tau_m": 10.0, "lambda": 0.005, "Ts": parts.TS})
    # swing: leg-support's hip PID without the dead-band inverse (the hip valve is the critically
    # lapped servo valve)
    parts.joint_reference(b, "hip")
    parts.joint_pid(b, "hip", Kp=2.6, Ki=2.2, Kd=0.0, dead_band=parts.NO_DEAD_BAND, steady=False)
    # hip pressure feedback: K_D / B_pD = 100 rad/s damps the hip cylinder-leg resonance in swing
    # (the ringing when the body hits the slider stop)
    pressure_feedback(b, "hip", K_D=100 * 50000.0)
    # swing (position control) at t0; 5 ms blend at each contact change
    b.component("switch", "ModeSwitch", {"T_blend": 0.005, "w_start": 0.0},
                connectors=["u_swing", "u_support", "contact", "u", "w"])
    # hoist force on the body [N]: 0.9 W from t0 (the body is lowered: swing, then touch-down),
    # 1.3 W from 1.5 s (lift-off); W = 230.535 N
    b.component("hoist", "SignalSource", {"offset": 0.9 * parts.WEIGHT, "step_height": 0.4 * parts.WEIGHT,
                                          "step_time": 1.5}, connectors=["y"])
    parts.valve(b, "hip", spool=parts.SERVO_VALVE, steady=False)
    # knee pressure feedback: the knee yields to force changes above K_D / B_pD = 10 rad/s, which
    # damps the locked-knee hydraulic spring at touch-down; needs the critically lapped servo valve
    pressure_feedback(b, "knee", K_D=10 * 50000.0)
    # Issue 17: the knee gets the hip's servo valve in this system (paper 001's proportional knee
    # valve, 0.1 mm overlap, 37 Hz, 1.6 ms solenoid lag, stays inside its overlap through the 25 ms
    # touch-down and the knee is a locked hydraulic spring: the foot bounced 7 times)
    parts.valve(b, "knee", spool=parts.SERVO_VALVE, steady=False)
    for j in parts.JOINTS:
        parts.cylinder(b, j, parts.PA_START_RIG[j])
    parts.leg(b, rig=RIG, body_force=True)

    parts.measure(b)
    parts.pid_inputs(b, "knee")
    parts.joint(b, "hip")
    b.connect("pid_knee.u", "knee_pf.u_in")
    b.connect("cyl_knee.F_hydraulic", "knee_pf.F_meas")
    parts.joint(b, "knee", command="knee_pf.u_out")
    parts.force_loop(b, compensated=True, to="switch.u_support")
    parts.pid_inputs(b, "hip")
    b.connect("pid_hip.u", "hip_pf.u_in")
    b.connect("cyl_hip.F_hydraulic", "hip_pf.F_meas")
    b.connect("hip_pf.u_out", "switch.u_swing")
    b.connect("leg.contact", "switch.contact")
    b.connect("switch.u", "valve_hip.u")
    b.connect("hoist.y", "leg.F_body")
    return parts.finish(b, stop=3.0, step=0.000125, also_ps_p0=("flc", "hip_pf", "knee_pf"))


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
