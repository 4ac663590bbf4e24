"""hdu-variable-load: the force-controlled HDU pushing the variable load (paper 002, sections 4 and 6).

The PI force loop of hdu-step following a ramp and a step against the load K = K0 + M |x|^3,
B = Bp0 + N x^2 (Table 2).  The source of this folder's SystemStructure.ssd and .ssv files
(hydroleg.ssp.builder); after an edit, `python -m hydroleg.ssp.builder regenerate
hdu-variable-load` rewrites them.
"""
from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.systems import hdu_parts

NOTE = "Generated from ssp/systems/hdu-variable-load/build_system.py by hydroleg.ssp.builder: edit that, not this file."
HDU = ["u", "F_out", "x_piston", "v_piston", "p1", "p2", "pL", "Q1", "Q2", "xv", "K_load", "B_load",
       "x_sim", "x_F_ref", "p1_sim", "p2_sim", "u_sim"]


def system() -> SystemBuilder:
    b = SystemBuilder("hdu-variable-load", "Force-controlled HDU pushing the variable stiffness/damping load (paper "
                      "002, sections 4 and 6)", note=NOTE)
    # the force reference [N]: a ramp to 500 from 0.1 s over 0.9 s, a 500 step at 1.5 s, 0 from 3 s
    b.component("reference", "SignalSource", {
        "ramp_height": 500.0, "ramp_start": 0.1, "ramp_duration": 0.9,
        "step_height": 500.0, "step_time": 1.5,
        "end_time": 3.0, "end_value": 0.0,
    })
    b.component("controller", "ForceController", dict(hdu_parts.PI_FORCE), sampled=True,
                connectors=["F_ref", "F_meas", "u", "e_V", "u_int"])
    # the variable load of Table 2: K0 [N/m], M [N/m4], Bp0 [N s/m], N [N s/m3]
    b.component("hdu", "VariableLoadHDU", {"variable_load": True, "K0": 1e6, "M": 1e15, "Bp0": 5e4, "N": 5e10},
                connectors=HDU)
    b.connect("reference.y", "controller.F_ref")
    b.connect("hdu.F_out", "controller.F_meas")
    b.connect("controller.u", "hdu.u")
    hdu_parts.supply(b, ["hdu"], ["hdu.beta_e"])
    # no power bonds: the HDU and its load are one FMU (docs/energy.md)
    b.default_experiment(stop=4.0, step=0.001, master="gauss-seidel")
    return b


if __name__ == "__main__":
    from pathlib import Path
    system().write_source(Path(__file__).parent)
