"""pythonfmu slave of IMC: glue only, the equations are in the C core next to it.

Variables, value references, units and ranges come from IMC.toml; all FMI and
ctypes plumbing is in fmus/slave_base.py (shipped into the FMU under a hashed
module name by fmus/build.py).
"""
from hydroleg.fmus.slave_base import CoreSlave as Fmi2Slave


class IMC(Fmi2Slave):
    description = "Internal model force controller (paper 000)."
