"""pythonfmu slave of ButterworthFilter: glue only, the equations are in the C core next to it.

Variables, value references, units and ranges come from ButterworthFilter.toml; all FMI and
ctypes plumbing is in fmus/slave_base.py (shipped into the FMU under a hashed
module name by fmus/build.py).
"""
from hydroleg.fmus.slave_base import CoreSlave as Fmi2Slave


class ButterworthFilter(Fmi2Slave):
    description = "Two-channel 3rd-order Butterworth low-pass with filtered numerical derivative."
