"""valgrind memcheck on a pythonfmu run, exit included (issue 32: items 3 and 4, and the
valgrind run of a pythonfmu system). One valgrind process (about a minute here) runs
valgrind_driver.py: item 3's call sequence, the lease's life-cycle calls, leg-support-imc
(12 pythonfmu FMUs) through `hydroleg simulate` with the C master kernel and the shim's fast
path, hdu-step with the iterative master (FMU states in C), then a normal interpreter exit.
Any invalid read or write, invalid free or use of an uninitialised value whose culprit is
our code (the shim, pythonfmu's library we ship, the C cores, the C kernel, the binding's logger:
valgrind_helpers.OURS) fails. Before the fixes: 44 errors in hl_step after item 3's
SetFMUstate, and one invalid read in finalizePythonInterpreter at exit per pythonfmu library
(12). Also the pythonfmu FMUs in the plain C host (tests/interop/native/host.c), where the
FMU loads libpython and pythonfmu finalizes the interpreter at exit (about 15 s)."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

import valgrind_helpers as vg

pytestmark = pytest.mark.skipif(not vg.available(), reason="valgrind or CPython's valgrind suppressions missing "
                                "(Debian: valgrind, python3; .ci/run installs them)")
HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def memcheck(tmp_path_factory):
    out = tmp_path_factory.mktemp("valgrind")
    xml = out / "memcheck.xml"
    p = vg.run_python([str(HERE / "valgrind_driver.py"), str(out)], xml, timeout=600)
    return p, vg.parse(xml), out


def test_the_run_completes_and_exits_normally(memcheck):
    p, errors, out = memcheck
    assert p.returncode == 0, p.stderr[-2000:]
    assert "driver done 0" in p.stdout, p.stdout[-2000:]
    assert (out / "imc.csv").exists() and (out / "hdu.csv").exists()


def _at_exit(e) -> bool:
    return any(fn in ("_dl_fini", "__run_exit_handlers", "exit") for fn, obj in e["frames"])


def test_no_memory_error_in_our_code_while_running(memcheck):
    errors = [e for e in memcheck[1] if not _at_exit(e)]
    assert not errors, vg.summary(errors)


def test_no_memory_error_in_our_code_at_exit(memcheck):
    errors = [e for e in memcheck[1] if _at_exit(e)]
    assert not errors, vg.summary(errors)


def test_pythonfmu_fmus_in_the_c_host_exit_included(tmp_path):
    """Three pythonfmu FMUs, 20 steps each, in the C host (no Python until the shim loads
    libpython); pythonfmu's interpreter is finalized by the shim's exit handler."""
    sys.path.insert(0, str(HERE / "native"))
    import native_helpers as nh
    from hydroleg.fmus import build
    if nh.runner("x86_64-linux").missing:
        pytest.skip(nh.runner("x86_64-linux").missing)
    lines = []
    for m in ("ServoValve", "LegMechanics", "SignalSource"):
        fmu = build.FMU_DIR / f"{m}.fmu"
        d = nh.unpack(fmu, tmp_path / "fmu" / m)
        pf, sf = nh.write_scenario(nh.scenario(m, n=20), tmp_path / "scenarios")
        lines.append(" ".join(map(str, (d / "binaries" / "linux64" / f"{m}.so", nh.token_of(fmu), pf, sf,
                                        tmp_path / f"{m}.txt"))))
    jobs = tmp_path / "jobs.txt"
    jobs.write_text("\n".join(lines) + "\n")
    xml = tmp_path / "memcheck.xml"
    p = vg.run([str(nh.host("x86_64-linux")), "run", str(jobs)], xml, timeout=300)
    assert p.returncode == 4 and "LIBPYTHON mapped" in p.stdout, (p.returncode, p.stdout[-500:], p.stderr[-2000:])
    assert all(len((tmp_path / f"{m}.txt").read_text().splitlines()) == 21
               for m in ("ServoValve", "LegMechanics", "SignalSource")), p.stderr[-2000:]
    errors = vg.parse(xml)
    assert not errors, vg.summary(errors)
