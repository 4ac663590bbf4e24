"""The FMI status codes and names the masters' messages use (ssp/binding/status.py); the FMI
calls themselves are ssp/binding's (an :class:`~hydroleg.ssp.binding.Instance` per unit)."""
from ..binding import DISCARD, ERROR, FATAL, OK, PENDING, STATUS_NAMES, WARNING, status_name  # noqa: F401
