"""The pythonfmu FMUs in a plain C importer (issue 28 item 5, second half).

tests/interop/native/host.c has no Python in it.  pythonfmu's library takes Python's
symbols from the process, so before, every pythonfmu FMU failed there in fmi2Instantiate
(`undefined symbol: _Py_NoneStruct`; stock pythonfmu FMUs need LD_PRELOAD of libpython on
Linux).  The shim now loads the libpython the FMU was built with (fmus/build.py libpython;
global, before pythonfmu's library) when the process has none, and pythonfmu starts the
interpreter in it.  Every model's scenario in one host process: the outputs equal the same
FMU's in fmpy bit for bit (the C fast path on the same core), libpython is then mapped
(the host's exit code 4, "LIBPYTHON mapped") and the process exits without an abort."""
from __future__ import annotations

import numpy as np
import pytest

import native_helpers as nh
from hydroleg.fmus import build

PLATFORM = "x86_64-linux"


@pytest.fixture(scope="module")
def host_run(tmp_path_factory):
    if nh.runner(PLATFORM).missing:
        pytest.skip(nh.runner(PLATFORM).missing)
    folder = tmp_path_factory.mktemp("pythonfmu-host")
    lines, outs = [], {}
    for m in nh.MODELS:
        fmu = build.FMU_DIR / f"{m}.fmu"
        d = nh.unpack(fmu, folder / "fmu" / m)
        pf, sf = nh.write_scenario(nh.scenario(m), folder / "scenarios")
        outs[m] = folder / "out" / f"{m}.txt"
        outs[m].parent.mkdir(parents=True, exist_ok=True)
        lines.append(" ".join(str(x) for x in (d / "binaries" / "linux64" / f"{m}.so", nh.token_of(fmu), pf, sf,
                                               outs[m])))
    jobs = folder / "jobs.txt"
    jobs.write_text("\n".join(lines) + "\n")
    r = nh.run_host(PLATFORM, nh.host(PLATFORM), "run", str(jobs), timeout=300)
    return r, {m: nh.read_outputs(o) for m, o in outs.items() if o.exists() and o.stat().st_size}


def test_the_host_ran_every_pythonfmu_fmu_with_python_loaded_by_the_fmu(host_run):
    r, got = host_run
    assert "undefined symbol" not in r.stderr and "run failed" not in r.stderr, r.stderr[-3000:]
    assert "LIBPYTHON mapped" in r.stdout and r.returncode == 4, (r.returncode, r.stdout[-500:], r.stderr[-2000:])
    assert sorted(got) == sorted(nh.MODELS)


@pytest.mark.parametrize("model", nh.MODELS)
def test_pythonfmu_fmu_in_the_c_host_equals_fmpy(host_run, model):
    got = host_run[1].get(model)
    assert got is not None, host_run[0].stderr[-2000:]
    want = nh.pythonfmu_outputs(model)
    assert got.shape == want.shape and np.array_equal(got, want), nh.rel_diff(got, want, model)
