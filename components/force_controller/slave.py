"""pythonfmu slave of ForceController: glue only, the equations are in the C core next to it.

Variables, value references, units and ranges come from ForceController.toml; all FMI and
ctypes plumbing is in fmus/slave_base.py (shipped into the FMU under a hashed
module name by fmus/build.py).
"""
from hydroleg.fmus.slave_base import CoreSlave as Fmi2Slave


class ForceController(Fmi2Slave):
    description = "Sampled PID force controller with output filter, saturation and anti-windup."
