"""The callbacks an instance gives its FMU: the logger (one per instance, no process-wide router)
and, for FMI 2.0, the memory functions.

FMI 2.0's fmi2CallbackLogger is variadic, which a ctypes callback cannot be: the FMU is given
``hl_fmi2_logger`` (hl_logger.c, compiled on first use into the build tree), which formats the
message and forwards it to the plain callback stored in the :class:`LogEnv` its
componentEnvironment points to.  FMI 3.0's fmi3LogMessageCallback is not variadic: a ctypes
callback is the logger itself.  Each instance owns its structures and callbacks and keeps them
alive as long as its FMU may call them.
"""
from __future__ import annotations

import ctypes
import functools
import sys
from ctypes import CFUNCTYPE, Structure, c_char_p, c_int, c_void_p
from pathlib import Path

from hydroleg.fmus import paths
from hydroleg.fmus.ccompile import compile_cached

SOURCE = Path(__file__).resolve().parent / "hl_logger.c"

# hl_log_forward: (componentEnvironment, instanceName, status, category, formatted message)
FORWARD = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
# fmi3LogMessageCallback: (instanceEnvironment, status, category, message)
FMI3_LOG = CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)


class LogEnv(Structure):
    """hl_log_env: what an FMI 2.0 instance's componentEnvironment points to."""
    _fields_ = [("forward", FORWARD)]


class Fmi2CallbackFunctions(Structure):
    """fmi2CallbackFunctions (the functions as plain addresses)."""
    _fields_ = [("logger", c_void_p), ("allocateMemory", c_void_p), ("freeMemory", c_void_p),
                ("stepFinished", c_void_p), ("componentEnvironment", c_void_p)]


@functools.cache
def fmi2_logger_address() -> int:
    """The address of hl_fmi2_logger (hl_logger.c compiled and loaded once per process)."""
    lib = ctypes.CDLL(str(compile_cached(SOURCE, paths.BINDING_DIR)))
    return ctypes.cast(lib.hl_fmi2_logger, c_void_p).value


@functools.cache
def _memory() -> tuple[int, int]:
    """The C library's calloc and free (their own addresses: no Python in an allocation)."""
    if sys.platform.startswith("win"):
        libc = ctypes.cdll.msvcrt
    else:
        libc = ctypes.CDLL(None)
    return ctypes.cast(libc.calloc, c_void_p).value, ctypes.cast(libc.free, c_void_p).value


def _text(b: bytes | None) -> str:
    return b.decode("utf-8", "replace") if b else ""


class Fmi2Callbacks:
    """One FMI 2.0 instance's fmi2CallbackFunctions; ``log(instance_name, status, category,
    message)`` gets each message as text (exceptions in it never reach the FMU)."""

    def __init__(self, log):
        def forward(env, instance_name, status, category, message):
            try:
                log(_text(instance_name), status, _text(category), _text(message))
            except Exception:   # never propagate into the FMU
                pass
        self.forward = FORWARD(forward)
        self.env = LogEnv(self.forward)
        calloc, free = _memory()
        self.struct = Fmi2CallbackFunctions(fmi2_logger_address(), calloc, free, None,
                                            ctypes.addressof(self.env))

    def pointer(self):
        return ctypes.byref(self.struct)


class Fmi3Logger:
    """One FMI 3.0 instance's fmi3LogMessageCallback (the instance's own name in each message)."""

    def __init__(self, name: str, log):
        def message(env, status, category, text):
            try:
                log(name, status, _text(category), _text(text))
            except Exception:   # never propagate into the FMU
                pass
        self.callback = FMI3_LOG(message)
