"""The platform binary of an extracted FMU: where it is, loading it, its functions, unloading it.

FMI 2.0 names the folder by platform (``binaries/linux64/<modelIdentifier>.so``), FMI 3.0 by
platform tuple (``binaries/x86_64-linux/<modelIdentifier>.so``).
"""
from __future__ import annotations

import ctypes
import os
import platform
import sys
from pathlib import Path

# (sys.platform prefix, FMI 2.0 system, FMI 3.0 system, extension)
_SYSTEMS = (("linux", "linux", "linux", ".so"), ("win", "win", "windows", ".dll"),
            ("darwin", "darwin", "darwin", ".dylib"))
# platform.machine() -> FMI 3.0 architecture
_ARCHITECTURES = {"x86_64": "x86_64", "amd64": "x86_64", "i386": "x86", "i686": "x86", "x86": "x86",
                  "aarch64": "aarch64", "arm64": "aarch64"}


class BindingError(Exception):
    """The FMU's binary cannot be found or loaded, or lacks a function it must have."""


def platform_folder(version: int, system: str | None = None, machine: str | None = None) -> tuple[str, str]:
    """(binaries sub-folder, library extension) of this machine (or of ``system`` / ``machine``)
    for an FMU of FMI ``version``: ("linux64", ".so"), ("x86_64-linux", ".so"), ("win64", ".dll"),
    ("x86_64-windows", ".dll"), ("darwin64", ".dylib"), ("aarch64-darwin", ".dylib"), ..."""
    system = system or sys.platform
    machine = (machine or platform.machine()).lower()
    for prefix, fmi2, fmi3, ext in _SYSTEMS:
        if system.startswith(prefix):
            break
    else:
        raise BindingError(f"no FMI platform for the system {system!r}")
    arch = _ARCHITECTURES.get(machine)
    if arch is None:
        raise BindingError(f"no FMI platform for the architecture {machine!r}")
    if version == 2:
        bits = "32" if arch == "x86" else "64"
        return f"{fmi2}{bits}", ext
    return f"{arch}-{fmi3}", ext


def binary_path(folder: Path, model_identifier: str, version: int) -> Path:
    """The binary of this platform in the extracted FMU ``folder``."""
    sub, ext = platform_folder(version)
    return Path(folder) / "binaries" / sub / f"{model_identifier}{ext}"


class Library:
    """One FMU binary, loaded (``ctypes.CDLL``) until :meth:`unload`."""

    def __init__(self, path: Path):
        path = Path(path).resolve()
        if not path.is_file():
            raise BindingError(f"the FMU has no binary for this platform: {path} does not exist")
        self.path = path
        added = os.add_dll_directory(str(path.parent)) if hasattr(os, "add_dll_directory") else None
        try:   # (Windows: the DLL's own folder is searched for the DLLs it needs)
            self.dll = ctypes.CDLL(str(path))
        except OSError as e:
            raise BindingError(f"cannot load {path}: {e}") from e
        finally:
            if added is not None:
                added.close()

    def function(self, name: str, restype, argtypes, required: bool = True):
        """The C function ``name`` with its signature, or None (when not ``required``)."""
        try:
            f = getattr(self.dll, name)
        except AttributeError:
            if required:
                raise BindingError(f"{self.path.name} does not export {name}") from None
            return None
        f.restype, f.argtypes = restype, argtypes
        return f

    def unload(self) -> None:
        """dlclose / FreeLibrary (the handle is dropped: the functions must not be called after)."""
        dll, self.dll = getattr(self, "dll", None), None
        if dll is None:
            return
        if sys.platform.startswith("win"):
            ctypes.windll.kernel32.FreeLibrary(ctypes.c_void_p(dll._handle))
        else:
            _dlclose(dll._handle)


def _dlclose(handle: int) -> None:
    f = ctypes.CDLL(None).dlclose
    f.argtypes, f.restype = [ctypes.c_void_p], ctypes.c_int
    f(handle)
