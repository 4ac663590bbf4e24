"""hdu-compensation: PI force control with the load characteristics compensator (paper 002, sections 3 and 7.2).

hdu-step's PI force loop against a softer practical load, the LoadCompensator between controller
and HDU making the loop see the desired load.  The source of this folder's SystemStructure.ssd and
.ssv files (hydroleg.ssp.builder); after an edit, `python -m hydroleg.ssp.builder regenerate
hdu-compensation` rewrites them.
"""
from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.systems import hdu_parts

NOTE = "Generated from ssp/systems/hdu-compensation/build_system.py by hydroleg.ssp.builder: edit that, not this file."
HDU = ["u", "F_out", "x_piston", "v_piston", "p1", "p2", "pL", "Q1", "Q2", "xv", "K_load", "B_load"]
# the practical load the HDU pushes (constant stiffness [N/m] and damping [N s/m]) and the desired
# one the compensated loop should see (paper 002, section 7: hdu-step's load)
PRACTICAL = {"K": 5e5, "Bp": 2.5e4}
DESIRED = {"K_D": 1e6, "B_pD": 5e4}


def system() -> SystemBuilder:
    b = SystemBuilder("hdu-compensation", "PI force control with the load characteristics compensator (paper 002, "
                      "sections 3 and 7.2)", note=NOTE)
    b.component("reference", "SignalSource", {"step_height": 1000.0, "step_time": 0.01})
    b.component("controller", "ForceController", dict(hdu_parts.PI_FORCE), sampled=True,
                connectors=["F_ref", "F_meas", "u", "e_V", "u_int"])
    b.component("compensator", "LoadCompensator", {**PRACTICAL, **DESIRED, "enabled": True, "Ts": 0.001},
                sampled=True, connectors=["u_in", "F_meas", "u_out", "u_c", "q_c", "Kq"])
    b.component("hdu", "VariableLoadHDU", {"variable_load": False, "K0": PRACTICAL["K"], "Bp0": PRACTICAL["Bp"]},
                connectors=HDU)
    b.connect("reference.y", "controller.F_ref")
    b.connect("hdu.F_out", "controller.F_meas")
    b.connect("controller.u", "compensator.u_in")
    b.connect("hdu.F_out", "compensator.F_meas")
    b.connect("compensator.u_out", "hdu.u")
    hdu_parts.supply(b, ["compensator", "hdu"], ["hdu.beta_e"])
    # no power bonds: the HDU and its load are one FMU (docs/energy.md)
    b.default_experiment(stop=0.3, step=0.001, master="gauss-seidel")
    return b


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
