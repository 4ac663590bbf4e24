"""hdu-step: PI force control of the HDU against the desired load (paper 002, section 7.1).

The source of this folder's SystemStructure.ssd and .ssv files (hydroleg.ssp.builder); after an
edit, `python -m hydroleg.ssp.builder regenerate hdu-step` rewrites them.
"""
from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.systems import hdu_parts

NOTE = "Generated from ssp/systems/hdu-step/build_system.py by hydroleg.ssp.builder: edit that, not this file."


def system() -> SystemBuilder:
    b = SystemBuilder("hdu-step", "PI force control of the HDU against the desired load (paper 002, section 7.1)",
                      note=NOTE)
    b.component("reference", "SignalSource", {"step_height": 1000.0, "step_time": 0.01})
    b.component("controller", "ForceController", {
        **hdu_parts.PI_FORCE,
        # steady start (issue 25): the integrator at the command hdu.u_hold
        "init_steady": True,
    }, sampled=True, connectors=["F_ref", "F_meas", "u", "e_V", "u_int", "u_hold"])
    b.component("hdu", "VariableLoadHDU", {
        "variable_load": False, "K0": 1e6, "Bp0": 5e4,
        # steady start (issue 25; the component default): p1, p2 and the spool at rest at x_start
        "init_steady": True,
    }, connectors=["u", "F_out", "x_piston", "v_piston", "p1", "p2", "pL", "Q1", "Q2", "xv", "K_load", "B_load",
                   "u_hold"])
    b.connect("reference.y", "controller.F_ref")
    b.connect("hdu.F_out", "controller.F_meas")
    b.connect("controller.u", "hdu.u")
    b.connect("hdu.u_hold", "controller.u_hold")
    hdu_parts.supply(b, ["hdu"], ["hdu.beta_e"])
    # no power bonds: the HDU and its load are one FMU (docs/energy.md)
    b.default_experiment(stop=0.3, step=0.001, master="gauss-seidel")
    return b


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
