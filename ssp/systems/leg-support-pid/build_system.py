"""leg-support-pid: paper 000's rig with the hip actuator force controlled by a PID force loop.

ForceController on the hip cylinder's hydraulic force drives the hip's servo valve; the knee holds
its angle by PID through the Butterworth filter; the foot on rigid ground (support_rigid; the
elastic pad by overriding the leg's ground parameters).  The shared parts are
ssp/systems/leg_parts.py.  The source of this folder's SystemStructure.ssd and .ssv files
(hydroleg.ssp.builder); after an edit, `python -m hydroleg.ssp.builder regenerate leg-support-pid`
rewrites them.
"""
from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.systems import leg_parts as parts

DESCRIPTION = ("Paper 000's rig with the hip actuator force controlled by PID force loop (ForceController on the hip "
               "cylinder's hydraulic force); the knee holds its angle by PID through the Butterworth filter; foot on "
               "the ground (support_rigid by default, the elastic pad by overriding the leg's ground parameters); "
               "proportional valves, transmission-line coupled asymmetric cylinders (0.25 ms, Jacobi)")


def hip_controller(b: SystemBuilder) -> None:
    # the PI force loop on the error voltage K_F (F_ref - F_meas) (K_F: the force sensor's gain
    # [V/N]); no output filter, no dead-band inverse (the hip's servo valve is critically lapped)
    b.component("force_ctrl", "ForceController", {
        "K_F": 0.001, "Kp": 0.11, "Ki": 2.0, "Kd": 0.0, "T_out": 0.0, "Ts": parts.TS, **parts.NO_DEAD_BAND,
    }, sampled=True, connectors=["F_ref", "F_meas", "u", "e_V", "u_int"])


def system() -> SystemBuilder:
    return parts.force_controlled_rig("leg-support-pid", DESCRIPTION, hip_controller, compensated=False)


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
