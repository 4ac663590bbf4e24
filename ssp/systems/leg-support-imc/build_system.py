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


def hip_controller(b: SystemBuilder) -> None:
    # the plant model M(s) = K_m / (tau_m s + 1) [N/V, s] (identified: ssp/tools/identify_imc.py)
    # and the IMC filter's time constant lambda [s]
    parts.compensated_force_controller(b, "IMC", {"K_m": 11050000.0, "tau_m": 10.0, "lambda": 0.005, "Ts": parts.TS})


def system() -> SystemBuilder:
    return parts.force_controlled_rig("leg-support-imc", DESCRIPTION, hip_controller, compensated=True,
                                      also_ps_p0=("flc",))


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
