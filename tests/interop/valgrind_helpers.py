"""valgrind memcheck on hydroleg's pythonfmu FMUs: run a Python command under it and keep the
errors whose culprit is our code (docs/architecture.md, "Ownership and teardown").

CPython runs with its suppressions (/usr/lib/valgrind/python3.supp) and PYTHONMALLOC=malloc
(docs: Misc/README.valgrind).  An error is ours when the innermost frame outside valgrind's
preload and glibc's string functions lies in an FMU binary (the shim and pythonfmu's library,
binaries/linux64/*.so), a C core (*_core_<digest>.so) or the C master kernel
(hl_master_<digest>.so): the reports from CPython itself and from the dynamic loader are
not about our code."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

SUPP = Path("/usr/lib/valgrind/python3.supp")
OURS = re.compile(r"/binaries/linux64/[^/]+\.so$|_core_[0-9a-f]+\.so$|hl_master_[0-9a-f]+\.so$|hl_logger_[0-9a-f]+\.so$")
PASS_THROUGH = re.compile(r"vgpreload_|/libc\.so")
# memory errors and uses of undefined values (memcheck's kinds)
KINDS = ("InvalidRead", "InvalidWrite", "InvalidFree", "MismatchedFree", "UninitCondition",
         "UninitValue", "SyscallParam", "Overlap", "InvalidJump")


def available() -> bool:
    return shutil.which("valgrind") is not None and SUPP.exists()


def _frames(error):
    stack = error.find("stack")
    return [] if stack is None else [(f.findtext("fn") or "?", f.findtext("obj") or "?")
                                     for f in stack.findall("frame")]


def culprit(frames):
    """The innermost frame that is not valgrind's preload or glibc's string functions."""
    return next(((fn, obj) for fn, obj in frames if not PASS_THROUGH.search(obj)), ("?", "?"))


def parse(xml_path: Path) -> list[dict]:
    """Every memory or undefined-value error (kind, what, frames) with its culprit in our code."""
    out = []
    for e in ET.parse(xml_path).getroot().iter("error"):
        kind = e.findtext("kind") or ""
        frames = _frames(e)
        fn, obj = culprit(frames)
        if kind in KINDS and OURS.search(obj):
            what = e.findtext("what") or e.findtext("xwhat/text") or kind
            out.append(dict(kind=kind, what=what, fn=fn, obj=obj, frames=frames))
    return out


def run(cmd: list[str], xml_path: Path, timeout: float, cwd=None) -> subprocess.CompletedProcess:
    """cmd under memcheck (a Python in it runs with PYTHONMALLOC=malloc); the XML report in xml_path."""
    env = dict(os.environ, PYTHONMALLOC="malloc")
    vg = ["valgrind", "--tool=memcheck", f"--suppressions={SUPP}", "--error-limit=no",
          "--xml=yes", f"--xml-file={xml_path}"]
    return subprocess.run(vg + cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def run_python(argv: list[str], xml_path: Path, timeout: float) -> subprocess.CompletedProcess:
    return run([sys.executable, *argv], xml_path, timeout)


def summary(errors: list[dict]) -> str:
    return "\n".join(f"{e['kind']}: {e['what']} in {e['fn']} ({e['obj']}); "
                     + " < ".join(fn for fn, obj in e["frames"][1:5]) for e in errors[:20])
