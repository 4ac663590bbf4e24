"""What the HDU systems share (hdu-step, hdu-step-split, hdu-compensation, hdu-variable-load;
paper 002): the PI force controller's gains and the hydraulic power unit's system parameters."""
from __future__ import annotations

from hydroleg.ssp.builder import SystemBuilder

# the PI force controller of paper 002 (section 7.1): gains [V/V, 1/s], output filter [s], sample time [s]
PI_FORCE = {"Kp": 0.8, "Ki": 1.2, "T_out": 0.05, "Ts": 0.001}
PS, P0, BETA_EFF = 7e6, 5e5, 8e8     # supply, return pressure [Pa]; the oil's effective bulk modulus [Pa]


def supply(b: SystemBuilder, pressures: list[str], bulk_modulus: list[str]) -> None:
    """The system parameters ps and p0 (binding the ``pressures`` components' ps and p0) and
    beta_eff (binding the parameters ``bulk_modulus``, 'component.variable')."""
    b.system_parameter("ps", PS, "Pa", "Supply pressure of the hydraulic power unit (absolute)",
                       binds=[f"{c}.ps" for c in pressures])
    b.system_parameter("p0", P0, "Pa", "Return (tank) pressure (absolute)", binds=[f"{c}.p0" for c in pressures])
    b.system_parameter("beta_eff", BETA_EFF, "Pa", "Effective bulk modulus of the oil in the cylinder chambers "
                       "and hoses", binds=list(bulk_modulus))
