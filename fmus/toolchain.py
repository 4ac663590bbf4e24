"""The C compiler and the flags every hydroleg C file is built with (bottom layer, with paths):
the cores, the FMI layers, the shim and the masters' C hot loop all take them from here."""
from __future__ import annotations

import os
import shutil

CFLAGS = ["-O2", "-std=c99", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
          "-fno-fast-math", "-D_POSIX_C_SOURCE=200809L"]


def compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise RuntimeError("no C compiler found: install gcc (Debian: apt-get install gcc)")
    return cc
