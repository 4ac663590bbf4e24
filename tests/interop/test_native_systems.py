"""The native FMUs (plain C, no Python) in the systems: build/native/ssp/<system>.ssp runs in our
masters, in OSP libcosim and in fmpy.ssp with the results of the pythonfmu systems (the same C
cores, compiled with the same flags, behind the same FMI semantics). Every experiment with the
native FMUs: tests/test_experiments.py."""
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from hydroleg.ssp import packing
from hydroleg.ssp.interop import nrmse_by_column, output_columns, run_fmpy_ssp
from hydroleg.ssp.master import simulate_ssp
from hydroleg.ssp.recorder import read_csv

from helpers import FMPY_SYSTEMS, STEP, STOP

SYSTEMS = packing.names()


def _native(name):
    return packing.ssp_path(name, "native")


@pytest.mark.parametrize("name", SYSTEMS)
def test_native_archive_holds_native_fmus_and_the_same_system(name):
    with zipfile.ZipFile(_native(name)) as zn, zipfile.ZipFile(packing.ssp_path(name)) as zp:
        assert zn.read("SystemStructure.ssd") == zp.read("SystemStructure.ssd")
        assert sorted(zn.namelist()) == sorted(zp.namelist())
        for res in (n for n in zn.namelist() if n.endswith(".ssv")):
            assert zn.read(res) == zp.read(res)
        for fmu in (n for n in zn.namelist() if n.endswith(".fmu")):
            import io
            inner = zipfile.ZipFile(io.BytesIO(zn.read(fmu))).namelist()
            assert "binaries/linux64/" + fmu.rsplit("/", 1)[1].replace(".fmu", ".so") in inner
            assert not any("pythonfmu" in n or n.endswith(".py") for n in inner), fmu


@pytest.mark.parametrize("master", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("name", SYSTEMS)
def test_our_masters_give_the_pythonfmu_results_bit_for_bit(name, master):
    h = STEP.get(name, 1e-3)
    a = simulate_ssp(str(packing.ssp_path(name)), STOP[name], h, master=master)
    b = simulate_ssp(str(_native(name)), STOP[name], h, master=master)
    assert a.columns == b.columns
    assert np.array_equal(np.asarray(a.data), np.asarray(b.data))


@pytest.mark.parametrize("name", FMPY_SYSTEMS)
def test_fmpy_ssp_runs_the_native_archives_as_the_pythonfmu_ones(name):
    h = STEP.get(name, 1e-3)
    a = run_fmpy_ssp(packing.ssp_path(name), STOP[name], h)
    b = run_fmpy_ssp(_native(name), STOP[name], h)
    cols = output_columns(_native(name))
    for c in cols:
        assert np.array_equal(a[c], b[c]), c


def _libcosim(path, name, out):
    p = subprocess.run([sys.executable, "-m", "hydroleg.ssp.interop", "libcosim", str(path),
                        "--stop", str(STOP[name]), "--step", str(STEP.get(name, 1e-3)), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    return read_csv(out)


@pytest.mark.parametrize("name", SYSTEMS)
def test_libcosim_runs_the_native_archives(tmp_path, name):
    """libcosim (C++, no Python of its own in the FMUs' way) on the native archive: every output
    within 1 % NRMSE of our master on the pythonfmu archive, as the pythonfmu archive is
    (tests/test_interop.py), and the same as our master on the native archive."""
    pytest.importorskip("libcosimpy")
    theirs = _libcosim(_native(name), name, tmp_path / "lc.csv")
    ours = simulate_ssp(str(packing.ssp_path(name)), STOP[name], STEP.get(name, 1e-3), master="jacobi")
    err = nrmse_by_column(theirs, ours, output_columns(_native(name)))
    assert len(err) >= 10 and max(err.values()) <= 1.0, err


def _ecos_binary():
    try:
        import ecospy
    except ImportError:
        return None
    from pathlib import Path
    exe = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if exe.exists() and not os.access(exe, os.X_OK):
        exe.chmod(exe.stat().st_mode | 0o111)   # the wheel ships it without the execute bit
    return exe if exe.exists() else None


@pytest.mark.parametrize("name", ["hdu-step", "hdu-compensation", "leg-position"])
def test_ecos_a_cpp_engine_runs_the_native_archives(tmp_path, name):
    """ecos (ecospy's `ecos simulate`, a C++ program without Python) on a native archive, with
    its parameter set "default": every output connector within 0.01 % of its range of our master,
    plus the rounding of ecos' CSV (6 decimals: 5e-7 in the signal's unit). The pythonfmu FMUs fail
    there (undefined symbol _Py_NoneStruct)."""
    exe = _ecos_binary()
    if exe is None:
        pytest.skip("ecospy not installed")
    h = STEP.get(name, 1e-3)
    p = subprocess.run([str(exe), "simulate", "--path", str(_native(name)), "--stopTime", str(STOP[name]),
                        "--stepSize", str(h), "--parameterSet", "default", "--noParallel", "-l", "warn"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    import csv
    rows = list(csv.reader(open(tmp_path / f"{name}.csv")))
    head = [c.strip().replace("::", ".").removesuffix("[REAL]") for c in rows[0]]
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    ours = simulate_ssp(str(packing.ssp_path(name)), STOP[name], h, master="jacobi")
    for c in output_columns(_native(name)):
        theirs = data[:, head.index(c)]
        o = np.interp(data[:, head.index("time")], ours.time, ours[c])
        rms = float(np.sqrt(np.mean((theirs - o) ** 2)))
        assert rms <= 5e-7 + 1e-4 * np.ptp(o), (c, rms, np.ptp(o))
