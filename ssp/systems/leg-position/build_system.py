"""leg-position: HyQ leg position control (paper 001) with a PID per joint.

Step references (+20 deg hip, -20 deg knee at 0.1 s), the Butterworth feedback filter, a PID per
joint, proportional valves coupled to asymmetric cylinders by transmission lines, the 2-DOF leg
with its hip fixed; the shared parts are ssp/systems/leg_parts.py.  The source of this folder's
SystemStructure.ssd and .ssv files (hydroleg.ssp.builder); after an edit,
`python -m hydroleg.ssp.builder regenerate leg-position` rewrites them.
"""
from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.systems import leg_parts as parts

DESCRIPTION = ("HyQ leg position control (paper 001): PID per joint, Butterworth feedback filter, proportional "
               "valves coupled to asymmetric cylinders by transmission lines (0.25 ms, Jacobi), 2-DOF leg")


def system() -> SystemBuilder:
    b = parts.builder("leg-position", DESCRIPTION)
    parts.joint_reference(b, "hip", parts.STEP)
    parts.joint_reference(b, "knee", -parts.STEP)
    parts.feedback_filter(b)
    # the joint PIDs [V/rad, V/(rad s), V s/rad] with the dead-band inverse of the valves' overlap;
    # steady start (issue 25): the integrators at the commands valve_*.u_hold that hold the spools there
    parts.joint_pid(b, "hip", Kp=4.4, Ki=2.2, Kd=0.02)
    parts.joint_pid(b, "knee", Kp=5.5, Ki=2.0, Kd=0.02)
    # proportional valves (steady start: the spools at the openings that feed the cylinders' seal
    # leakage cyl_*.QL) and the cylinders
    parts.actuators(b, parts.PA_START_FIXED_HIP)
    parts.leg(b)
    parts.measure(b)
    for j in parts.JOINTS:
        parts.pid_inputs(b, j)
    for j in parts.JOINTS:
        parts.joint(b, j, command=f"pid_{j}.u", steady=f"pid_{j}")
    return parts.finish(b, stop=1.5, step=0.00025)


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
