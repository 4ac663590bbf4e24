"""pythonfmu slave of FeedbackLinearisation: glue only, the equations are in the C core next to it.

Variables, value references, units and ranges come from FeedbackLinearisation.toml; all FMI and
ctypes plumbing is in fmus/slave_base.py (shipped into the FMU under a hashed
module name by fmus/build.py).
"""
from hydroleg.fmus.slave_base import CoreSlave as Fmi2Slave


class FeedbackLinearisation(Fmi2Slave):
    description = "Feedback-linearising MIMO joint position controller (paper 001 sec. IV.C, eq. 13 / 16) with valve overlap inverse."
