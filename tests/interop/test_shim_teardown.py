"""Processes that ran pythonfmu FMUs exit normally (issue 32 item 4).

pythonfmu 0.7.0's library wrote into a freed block at every process exit, once per FMU
library (its global shared_ptr<PyState> destroyed by the exit handlers, then reset by its
ELF destructor); the CLI and the test session left with os._exit to hide the glibc aborts
this caused now and then.  The shim now resets that pointer from an exit handler of its
own that runs first (fmus/shim/fmi2_shim.c; docs/architecture.md "Ownership and
teardown"), and every entry point exits normally: run many times here, and under valgrind
in test_valgrind.py."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from hydroleg.ssp import packing

ABORT = re.compile(r"corrupted|double free|free\(\)|malloc\(\)|munmap_chunk|Aborted|Segmentation fault|"
                   r"core dumped|Fatal Python error|stack smashing", re.I)
# pythonfmu FMUs: the HDU (3), its split twin (5: ServoValve, AsymmetricCylinder, VariableLoad ...),
# the leg on its rig (12)
SYSTEMS = ("hdu-step", "hdu-step-split", "leg-support-imc")
RUNS = 20


def _cli() -> list[str]:
    script = Path(sys.executable).with_name("hydroleg")    # the console script: ssp.cli.entry
    return [str(script)] if script.exists() else [sys.executable, "-m", "hydroleg.ssp.cli"]


def test_cli_simulations_exit_normally_many_times(tmp_path):
    """20 processes, each `hydroleg simulate` of a whole pythonfmu system, each ending with a
    normal interpreter exit (exit handlers, library destructors): exit code 0, no glibc or
    CPython abort text."""
    failures = []
    for k in range(RUNS):
        name = SYSTEMS[k % len(SYSTEMS)]
        out = tmp_path / f"{k}.csv"
        p = subprocess.run(_cli() + ["simulate", name, "--stop", "0.01", "--step", "0.00025", "--out", str(out)],
                           capture_output=True, text=True, timeout=120)
        if p.returncode != 0 or ABORT.search(p.stderr) or not out.exists():
            failures.append((k, name, p.returncode, p.stderr[-600:]))
    assert not failures, failures


def test_libcosim_runner_exits_normally(tmp_path):
    """The libcosim runner (python -m hydroleg.ssp.interop, its own process) exits normally
    too, its FMU instances freed by libcosim at the end of the process."""
    pytest.importorskip("libcosimpy")
    for k in range(4):
        out = tmp_path / f"{k}.csv"
        p = subprocess.run([sys.executable, "-m", "hydroleg.ssp.interop", "libcosim",
                            str(packing.ssp_path(SYSTEMS[k % 2])), "--stop", "0.02", "--step", "0.00025",
                            "--out", str(out)], capture_output=True, text=True, timeout=120)
        assert p.returncode == 0 and not ABORT.search(p.stderr) and out.exists(), (k, p.returncode, p.stderr[-600:])
