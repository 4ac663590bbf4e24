"""hdu-step-split: hdu-step with the HDU split at its power bonds (docs/energy.md).

ServoValve -> AsymmetricCylinder (symmetric: no rod, Table 1's area) -> VariableLoad (piston
mass, seal friction, load); coupled exactly these are VariableLoadHDU's equations.  The source of
this folder's SystemStructure.ssd and .ssv files (hydroleg.ssp.builder); after an edit,
`python -m hydroleg.ssp.builder regenerate hdu-step-split` rewrites them.
"""
import math

from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.systems import hdu_parts

NOTE = "Generated from ssp/systems/hdu-step-split/build_system.py by hydroleg.ssp.builder: edit that, not this file."
DESCRIPTION = ("hdu-step (PI force control of the HDU against the desired load, paper 002, section 7.1) with the HDU "
               "split at its power bonds: ServoValve, AsymmetricCylinder (symmetric: no rod, Table 1's area) and "
               "VariableLoad (piston mass, seal friction, load)")
PS, P0 = hdu_parts.PS, hdu_parts.P0   # the supply and return pressures of hdu-step
AP = 3.368e-4              # VariableLoadHDU's effective piston area A_p (paper 002, Table 1) [m2]


def _components(b: SystemBuilder) -> None:
    b.component("reference", "SignalSource", {"step_height": 1000.0, "step_time": 0.01})
    b.component("controller", "ForceController", {
        **hdu_parts.PI_FORCE,
        # steady start (issue 25): the integrator at the command valve.u_hold
        "init_steady": True,
    }, sampled=True, connectors=["F_ref", "F_meas", "u", "e_V", "u_int", "u_hold"])
    b.component("valve", "ServoValve", {
        # steady start (issue 25): the spool at the opening that feeds cyl.QL
        "init_steady": True,
    }, connectors=["u", "pA", "pB", "xv", "qA", "qB", "q_hold", "u_hold"])
    b.component("cyl", "AsymmetricCylinder", {
        "D_bore": math.sqrt(4 * AP / math.pi), "d_rod": 0.0,   # symmetric, with Table 1's area
        "stroke": 0.05,                                         # Table 1's stroke L
        "V_hoseA": 0.0, "V_deadA": 6.2e-7,                      # Table 1's pipe volumes V_g1, V_g2
        "V_hoseB": 0.0, "V_deadB": 8.6e-7,
        "C_leak": 2.38e-13,                                     # Table 1's internal leakage C_ip
        # no friction or end stops here: they are the load's (VariableLoad)
        "F_s": 0.0, "F_c": 0.0, "b_v": 0.0, "k_endstop": 0.0, "d_endstop": 0.0,
        "pA_start": (PS + P0) / 2, "pB_start": (PS + P0) / 2,    # used only with init_steady = false
        # steady start (issue 25): pA, pB from the load force load.F_hold at x_start, pA + pB = ps + p0
        # (the system's p0)
        "init_steady": True,
    }, connectors=["qA", "qB", "x_piston", "v_piston", "pA", "pB", "F_piston", "F_hold", "QL"])
    b.component("load", "VariableLoad", {"variable_load": False, "K0": 1e6, "Bp0": 5e4},
                connectors=["F_piston", "x_piston", "v_piston", "x_F", "F_out", "K_load", "B_load", "F_hold"])


def _wiring(b: SystemBuilder) -> None:
    b.connect("reference.y", "controller.F_ref")
    b.connect("load.F_out", "controller.F_meas")
    b.connect("controller.u", "valve.u")
    b.connect("valve.qA", "cyl.qA")
    b.connect("valve.qB", "cyl.qB")
    b.connect("cyl.pA", "valve.pA")
    b.connect("cyl.pB", "valve.pB")
    b.connect("cyl.F_piston", "load.F_piston")
    b.connect("load.x_piston", "cyl.x_piston")
    b.connect("load.v_piston", "cyl.v_piston")
    # the steady start: the load's holding force, the seal leakage, the valve's holding command
    b.connect("load.F_hold", "cyl.F_hold")
    b.connect("cyl.QL", "valve.q_hold")
    b.connect("valve.u_hold", "controller.u_hold")


def system() -> SystemBuilder:
    b = SystemBuilder("hdu-step-split", DESCRIPTION, note=NOTE)
    _components(b)
    _wiring(b)
    hdu_parts.supply(b, ["valve", "cyl"], ["cyl.beta_eff"])
    b.power_bond("port A", a=("valve", "pA", "qA"), b=("cyl", "pA", "qA"), power="p q")
    b.power_bond("port B", a=("valve", "pB", "qB"), b=("cyl", "pB", "qB"), power="p q")
    b.power_bond("rod", a=("cyl", "F_piston", "v_piston"), b=("load", "F_piston", "v_piston"), power="F v")
    b.default_experiment(stop=0.3, step=0.00025, master="gauss-seidel")
    return b


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
