"""pythonfmu slave of VariableLoadHDU: glue only, the equations are in the C core next to it.

Variables, value references, units and ranges come from VariableLoadHDU.toml; all FMI and
ctypes plumbing is in fmus/slave_base.py (shipped into the FMU under a hashed
module name by fmus/build.py).
"""
from hydroleg.fmus.slave_base import CoreSlave as Fmi2Slave


class VariableLoadHDU(Fmi2Slave):
    description = "Variable-load hydraulic drive unit of paper 002 (valve + symmetric cylinder + K(x), B(x) load) in one stiff C core."
