"""pythonfmu slave of LegMechanics: glue only, the equations are in the C core next to it.

Variables, value references, units and ranges come from LegMechanics.toml; all FMI and
ctypes plumbing is in fmus/slave_base.py (shipped into the FMU under a hashed
module name by fmus/build.py).
"""
from hydroleg.fmus.slave_base import CoreSlave as Fmi2Slave


class LegMechanics(Fmi2Slave):
    description = "Planar 2-DOF HyQ leg of paper 001 (eq. 9) on a fixed hip, cylinder forces to joint torques through mounting-triangle lever arms, in one C core."
