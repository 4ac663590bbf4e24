"""The kinds of value the masters move, from a variable's type in fmpy's model description:
FMI 2.0 Real / Integer / Enumeration / Boolean / String, FMI 3.0 Float64 / Int8 .. UInt64 /
Enumeration / Boolean / String."""
from __future__ import annotations

REAL, INTEGER, BOOLEAN, STRING = "Real", "Integer", "Boolean", "String"
_KINDS = {"Real": REAL, "Float64": REAL,
          "Integer": INTEGER, "Enumeration": INTEGER,
          **{t: INTEGER for t in ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")},
          "Boolean": BOOLEAN, "String": STRING}


def kind(type_name: str | None) -> str | None:
    """"Real", "Integer", "Boolean" or "String" for a variable (or SSD connector) type; any other
    type (FMI 3 Float32, Binary, Clock) is returned as it is: the masters move none of them.
    The Integer values are set and got as Int32 (fmi2Integer, fmi3Int32)."""
    if type_name is None:
        return None
    return _KINDS.get(type_name, type_name)
