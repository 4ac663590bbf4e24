"""leg-support-imc: paper 000's rig, the hip force controlled by the internal model controller.

IMC -> VelocityCompensator -> FlowCompensator on the hip cylinder's hydraulic force drives the
hip's servo valve; the knee holds its angle by PID through the Butterworth filter; the foot on
rigid ground (support_rigid; the elastic pad by overriding the leg's ground parameters).  The
shared parts are ssp/systems/leg_parts.py.  The source of this folder's SystemStructure.ssd and
.ssv files (hydroleg.ssp.builder); after an edit, `python -m hydroleg.ssp.builder regenerate
leg-support-imc` rewrites them.
"""
from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.systems import leg_parts as parts

DESCRIPTION = ("Paper 000's rig with the hip actuator force controlled by flow + velocity compensation and the "
               "internal model controller (IMC -> VelocityCompensator -> FlowCompensator); the knee holds its angle "
               "by PID through the Butterworth filter; foot on the ground (support_rigid by default, the elastic pad "
               "by overriding the leg's ground parameters); proportional valves, transmission-line coupled asymmetric "
               "cylinders (0.25 ms, Jacobi)")
F0 = 300.0                       # hip force reference F0 [N] (sine added by the experiments)
# components/leg_mechanics/support_rigid.ssv (rigid ground, 20 kg body on the slider) with the pose
# of leg-position (hip 30 deg, knee -60 deg: the foot straight below the hip, 0.5196 m) and the
# foot on the ground at its static penetration W / k_ground (y_ground from the hip's start height)
RIG = {**parts.SUPPORT_RIGID, "y_ground": parts.GROUND_AT_REST}


def system() -> SystemBuilder:
    b = parts.builder("leg-support-imc", DESCRIPTION)
    parts.force_reference(b, F0)
    parts.joint_reference(b, "knee")                # hold the start pose
    parts.feedback_filter(b)
    # the knee PID [V/rad, V/(rad s), V s/rad] with the dead-band inverse of its valve's overlap;
    # steady start (issue 25): the integrator at the command valve_knee.u_hold
    parts.joint_pid(b, "knee", Kp=3.3, Ki=2.0, Kd=0.0)
    # the plant model M(s) = K_m / (tau_m s + 1) [N/V, s] (identified: ssp/tools/identify_imc.py)
    # and the IMC filter's time constant lambda [s]
    parts.compensated_force_controller(b, "IMC", {"K_m": 11050000.0, "tau_m": 10.0, "lambda": 0.005, "Ts": parts.TS})
    # the hip's servo valve starts centred; the knee's proportional valve at its holding opening
    parts.actuators(b, parts.PA_START_RIG, hip={"spool": parts.SERVO_VALVE, "steady": False})
    parts.leg(b, rig=RIG)
    parts.measure(b)
    parts.pid_inputs(b, "knee")
    parts.joint(b, "hip")
    parts.joint(b, "knee", command="pid_knee.u", steady="pid_knee")
    parts.force_loop(b, compensated=True)
    return parts.finish(b, stop=3.0, step=0.00025, also_ps_p0=("flc",))


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
