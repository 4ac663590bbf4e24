"""Our own ctypes binding of the FMI 2.0 and 3.0 co-simulation C API: the one place in the
product that calls an FMU's functions (fmpy stays for reading model descriptions and
extracting archives).

- :func:`load` an extracted FMU's platform binary for one :class:`Instance` (library.py finds
  and loads it; instance.py makes the calls, returning the FMU's raw status);
- callbacks.py: each instance's own logger (FMI 2.0 through the variadic ``hl_fmi2_logger`` of
  hl_logger.c, compiled on first use) and memory functions; no process-wide state;
- status.py: the status codes and names; variables.py: the kinds of value the masters move.
"""
from .instance import (POINTER_KEYS, Fmi2Instance, Fmi3Instance, Instance, Logger, ValueReference,  # noqa: F401
                       function_name, load)
from .library import BindingError, binary_path, platform_folder  # noqa: F401
from .status import DISCARD, ERROR, FATAL, OK, PENDING, STATUS_NAMES, WARNING, status_name  # noqa: F401
from .variables import BOOLEAN, INTEGER, REAL, STRING, kind  # noqa: F401
