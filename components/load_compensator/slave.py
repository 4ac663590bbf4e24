"""pythonfmu slave of LoadCompensator: glue only, the equations are in the C core next to it.

Variables, value references, units and ranges come from LoadCompensator.toml; all FMI and
ctypes plumbing is in fmus/slave_base.py (shipped into the FMU under a hashed
module name by fmus/build.py).
"""
from hydroleg.fmus.slave_base import CoreSlave as Fmi2Slave


class LoadCompensator(Fmi2Slave):
    description = "Load characteristics compensator G_c(s) of paper 002, eq. 1-2."
