"""pythonfmu slave of FlowCompensator: glue only, the equations are in the C core next to it.

Variables, value references, units and ranges come from FlowCompensator.toml; all FMI and
ctypes plumbing is in fmus/slave_base.py (shipped into the FMU under a hashed
module name by fmus/build.py).
"""
from hydroleg.fmus.slave_base import CoreSlave as Fmi2Slave


class FlowCompensator(Fmi2Slave):
    description = "Servo-valve flow compensator (paper 000)."
