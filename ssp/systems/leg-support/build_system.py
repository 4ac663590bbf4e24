"""leg-support: paper 000's rig, part 1 -- the leg dropped onto rigid ground, both joints held by PID.

The HyQ leg (LegMechanics, support_rig = true) on a vertical slider carrying the body, its foot
10 mm above rigid ground; both joints hold the start pose (30 / -60 deg) by PID through the
Butterworth filter, proportional valves and transmission-line coupled asymmetric cylinders.  The
shared parts are ssp/systems/leg_parts.py.  The source of this folder's SystemStructure.ssd and
.ssv files (hydroleg.ssp.builder); after an edit, `python -m hydroleg.ssp.builder regenerate
leg-support` rewrites them.
"""
import math

from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.systems import leg_parts as parts

DESCRIPTION = ("Paper 000's rig, part 1: the HyQ leg (LegMechanics, support_rig = true) on a vertical slider "
               "carrying the body, dropped 10 mm onto rigid ground; both joints hold 30 / -60 deg by PID through the "
               "Butterworth filter, proportional valves and transmission-line coupled asymmetric cylinders "
               "(0.25 ms, Jacobi)")
# components/leg_mechanics/support_rigid.ssv (rigid ground, 20 kg body on the slider) with the pose
# of leg-position (hip 30 deg, knee -60 deg: the foot straight below the hip, 0.5196 m) and the
# ground 10 mm below the foot (y_ground from the hip's start height).  The foot's depth as this
# system first wrote it, 0.3 sqrt(3) m: its last digit differs from parts.FOOT_DEPTH's (the same
# depth from the two links' cosines), kept so that the system runs as before.
RIG = {**parts.SUPPORT_RIGID, "y_ground": -(0.3 * math.sqrt(3) + 0.01)}


def system() -> SystemBuilder:
    b = parts.builder("leg-support", DESCRIPTION)
    parts.joint_reference(b, "hip")                 # hold the start pose: no step
    parts.joint_reference(b, "knee")
    parts.feedback_filter(b)
    # the joint PIDs [V/rad, V/(rad s), V s/rad] with the dead-band inverse of the valves' overlap;
    # steady start (issue 25): the integrators at the commands valve_*.u_hold that hold the spools there
    parts.joint_pid(b, "hip", Kp=2.6, Ki=2.2, Kd=0.0)
    parts.joint_pid(b, "knee", Kp=3.3, Ki=2.0, Kd=0.0)
    parts.actuators(b, parts.PA_START_RIG)
    parts.leg(b, rig=RIG)
    parts.measure(b)
    for j in parts.JOINTS:
        parts.pid_inputs(b, j)
    for j in parts.JOINTS:
        parts.joint(b, j, command=f"pid_{j}.u", steady=f"pid_{j}")
    return parts.finish(b, stop=1.0, step=0.000125)


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
