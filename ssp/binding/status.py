"""The FMI status codes (the same numbers in FMI 2.0 and 3.0; fmi2Pending is FMI 2 only) and
their names, for the messages of the callers that turn a status into an error."""
from __future__ import annotations

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
STATUS_NAMES = tuple(f"fmi2{n}" for n in _NAMES)   # by status, FMI 2.0's names


def status_name(status: int, version: int = 2) -> str:
    """"fmi2Error", "fmi3OK", ...; "status 7" for a number no FMI status has."""
    if 0 <= status < len(_NAMES) - (version == 3):
        return f"fmi{version}{_NAMES[status]}"
    return f"status {status}"
