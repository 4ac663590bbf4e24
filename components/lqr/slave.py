"""pythonfmu slave of LQR: glue only, the control law is in the C core next to it.

Variables, value references, units and ranges come from LQR.toml; all FMI and
ctypes plumbing is in fmus/slave_base.py (shipped into the FMU under a hashed
module name by fmus/build.py).
"""
from hydroleg.fmus.slave_base import CoreSlave as Fmi2Slave


class LQR(Fmi2Slave):
    description = "Sampled MIMO LQR joint-position controller with two integrators, saturation and anti-windup."
