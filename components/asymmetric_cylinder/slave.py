"""pythonfmu slave of AsymmetricCylinder: glue only, the equations are in the C core next to it.

Variables, value references, units and ranges come from AsymmetricCylinder.toml; all FMI and
ctypes plumbing is in fmus/slave_base.py (shipped into the FMU under a hashed
module name by fmus/build.py).
"""
from hydroleg.fmus.slave_base import CoreSlave as Fmi2Slave


class AsymmetricCylinder(Fmi2Slave):
    description = "Asymmetric hydraulic cylinder of paper 001 (eq. 1-2): chamber pressures, Stribeck friction, end stops; rod motion imposed."
