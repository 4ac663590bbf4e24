"""SSP co-simulation orchestration."""
from hydroleg import fmus as _fmus  # noqa: F401  (its __init__ keeps OpenBLAS single-threaded: the one guard)

