"""leg-position-fl: HyQ leg position control (paper 001) by feedback linearisation.

leg-position with the two PIDs replaced by one FeedbackLinearisation (the modified law, eq. 16)
fed by the filtered angles and rates and the chamber pressures; the shared parts are
ssp/systems/leg_parts.py.  The source of this folder's SystemStructure.ssd and .ssv files
(hydroleg.ssp.builder); after an edit, `python -m hydroleg.ssp.builder regenerate leg-position-fl`
rewrites them.
"""
from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.systems import leg_parts as parts

DESCRIPTION = ("HyQ leg position control (paper 001): feedback linearisation (modified, eq. 16), Butterworth "
               "feedback filter, proportional valves coupled to asymmetric cylinders by transmission lines "
               "(0.25 ms, Jacobi), 2-DOF leg")
FL = ["q_ref_hip", "q_ref_knee", "q_hip", "q_knee", "dq_hip", "dq_knee", "pA_hip", "pB_hip", "pA_knee", "pB_knee",
      "u_hip", "u_knee", "ddq_hip", "ddq_knee", "F_hip", "F_knee", "U_hip", "U_knee", "Uff_hip", "Uff_knee",
      "Vlin_hip", "Vlin_knee", "Fq_hip", "Fq_knee", "Gq_11", "Gq_12", "Gq_21", "Gq_22", "branch_hip", "branch_knee"]


def system() -> SystemBuilder:
    b = parts.builder("leg-position-fl", DESCRIPTION)
    parts.joint_reference(b, "hip", parts.STEP)
    parts.joint_reference(b, "knee", -parts.STEP)
    parts.feedback_filter(b)
    # Modified law (eq. 16) with the tuned gains (components/feedback_linearisation/README.md,
    # "Gains"): k_d = 0.2 V s/rad ~ the valve voltage per joint rate, so k_d q_ref' is the flow
    # feed-forward of the reference rate; k_p = 3 V/rad; no reference jerk in volts.  Table II's
    # literal set: components/feedback_linearisation/fl_table2_modified.ssv.
    b.component("fl", "FeedbackLinearisation", {
        "Ts": parts.TS, "modified": True,
        "k1a": 0.0, "k1d": 0.2, "k1p": 3.0,
        "k2a": 0.0, "k2d": 0.2, "k2p": 3.0,
        "k_jerk_ref": 0.0,
    }, sampled=True, multiplier=parts.MULTIRATE, connectors=FL)
    parts.multivariable_loop(b, "fl")    # the valves start centred (no steady start)
    for j in parts.JOINTS:
        b.connect(f"cyl_{j}.pA", f"fl.pA_{j}")
        b.connect(f"cyl_{j}.pB", f"fl.pB_{j}")
    return parts.finish(b, stop=1.5, step=0.00025)


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
