"""leg-position-lqr: HyQ leg position control (paper 001) by LQR with two integrators.

leg-position with the two PIDs replaced by one LQR (its default gains) fed by the filtered
angles and rates and the cylinders' hydraulic forces; the shared parts are
ssp/systems/leg_parts.py.  The source of this folder's SystemStructure.ssd and .ssv files
(hydroleg.ssp.builder); after an edit, `python -m hydroleg.ssp.builder regenerate leg-position-lqr`
rewrites them.
"""
from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.systems import leg_parts as parts

DESCRIPTION = ("HyQ leg position control (paper 001): LQR with two integrators, Butterworth feedback filter, "
               "proportional valves coupled to asymmetric cylinders by transmission lines (0.25 ms, Jacobi), "
               "2-DOF leg")
LQR = ["q_ref_hip", "q_ref_knee", "q_hip", "q_knee", "dq_hip", "dq_knee", "F_hip", "F_knee", "u_hip", "u_knee",
       "z_hip", "z_knee"]


def system() -> SystemBuilder:
    b = parts.builder("leg-position-lqr", DESCRIPTION)
    parts.joint_reference(b, "hip", parts.STEP)
    parts.joint_reference(b, "knee", -parts.STEP)
    parts.feedback_filter(b)
    # the gains are the component's; the dead-band inverse of the valves' overlap
    b.component("lqr", "LQR", {"Ts": parts.TS, **parts.DEAD_BAND}, sampled=True, multiplier=parts.MULTIRATE,
                connectors=LQR)
    parts.multivariable_loop(b, "lqr")    # the valves start centred (no steady start)
    for j in parts.JOINTS:
        b.connect(f"cyl_{j}.F_hydraulic", f"lqr.F_{j}")
    return parts.finish(b, stop=1.5, step=0.00025)


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
