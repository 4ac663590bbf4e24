"""The Python side of ssp/kernel/hl_master.h, read from the header itself: its ctypes
structures and its constants (``#define`` and ``enum``), so that no layout or constant of the
masters' C kernel is written twice.  It reads the subset the header keeps to (its comment)."""
from __future__ import annotations

import ctypes
import re
from dataclasses import dataclass
from pathlib import Path

_SCALARS = {"long": ctypes.c_long, "int": ctypes.c_int, "double": ctypes.c_double,
            "unsigned": ctypes.c_uint}
_POINTER_TYPES = ("hl_fn",)
_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
_DEFINE = re.compile(r"^#define\s+(\w+)\s+([-+0-9.eE]+)\s*$", re.M)
_ENUM = re.compile(r"\benum\s*\{([^}]*)\}\s*;")
_STRUCT = re.compile(r"typedef\s+struct\s*\{([^}]*)\}\s*(\w+)\s*;")


@dataclass(frozen=True)
class Header:
    constants: dict[str, int | float]
    structs: dict[str, type]


def _number(text: str) -> int | float:
    try:
        return int(text)
    except ValueError:
        return float(text)


def _field_type(decl_type: str, pointer: bool):
    if pointer or decl_type in _POINTER_TYPES:
        return ctypes.c_void_p
    try:
        return _SCALARS[decl_type]
    except KeyError:
        raise ValueError(f"hl_master.h: field type {decl_type!r} is not one cdecl.py reads") from None


def _fields(body: str) -> list[tuple[str, object]]:
    """The fields of a struct body, in order: 'const long *a, b;' -> [('a', void*), ('b', long)]."""
    out = []
    for decl in filter(None, (d.strip() for d in body.split(";"))):
        m = re.match(r"(?:const\s+)?(\w+)\s+(.*)$", decl, re.S)
        if not m:
            raise ValueError(f"hl_master.h: cannot read the field declaration {decl!r}")
        base, names = m.groups()
        for name in names.split(","):
            name = name.strip()
            pointer = name.startswith("*")
            out.append((name.lstrip("* ").strip(), _field_type(base, pointer)))
    return out


def read(path: Path) -> Header:
    text = _COMMENT.sub("", Path(path).read_text())
    constants: dict[str, int | float] = {k: _number(v) for k, v in _DEFINE.findall(text)}
    for body in _ENUM.findall(text):
        for item in filter(None, (i.strip() for i in body.split(","))):
            name, _, value = item.partition("=")
            constants[name.strip()] = _number(value.strip())
    structs = {name: type(name, (ctypes.Structure,), {"_fields_": _fields(body)})
               for body, name in _STRUCT.findall(text)}
    return Header(constants, structs)
