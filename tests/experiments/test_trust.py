"""Every system's default run passes its trust checks (docs/energy.md): no power bond above
the 1 % energy tolerance, no plausibility warning of a component.  The default run: the
SSD's DefaultExperiment stop time, at the master and step of the experiments that use the
system (ssp/experiments: HDU Gauss-Seidel 1 ms, hdu-step-split 0.25 ms, leg Gauss-Seidel
0.25 ms, support-phases 0.125 ms).  The experiments' own runs are checked by `hydroleg run` (summary.json energy /
plausibility; measured in docs/energy.md)."""
from __future__ import annotations

import warnings

import pytest

from hydroleg.ssp import packing
from hydroleg.ssp.master import simulate_ssp
from hydroleg.ssp.masters import energy

DEFAULT_RUNS = {
    "hdu-step": ("gauss-seidel", 1e-3), "hdu-compensation": ("gauss-seidel", 1e-3),
    "hdu-variable-load": ("gauss-seidel", 1e-3), "hdu-step-split": ("gauss-seidel", 2.5e-4),
    "leg-position": ("gauss-seidel", 2.5e-4), "leg-position-fl": ("gauss-seidel", 2.5e-4),
    "leg-position-lqr": ("gauss-seidel", 2.5e-4), "leg-support": ("gauss-seidel", 2.5e-4),
    "leg-support-pid": ("gauss-seidel", 2.5e-4), "leg-support-imc": ("gauss-seidel", 2.5e-4),
    "leg-support-improved-imc": ("gauss-seidel", 2.5e-4), "leg-support-phases": ("gauss-seidel", 1.25e-4),
}


def test_every_system_has_a_default_run():
    assert set(DEFAULT_RUNS) == set(packing.names())


@pytest.mark.parametrize("system", list(DEFAULT_RUNS))
def test_default_run_passes_the_energy_and_plausibility_checks(system):
    master, step = DEFAULT_RUNS[system]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = simulate_ssp(str(packing.ssp_path(system)), None, step, master)
    found = [str(w.message) for w in caught if "energy residual" in str(w.message)
             or "plausibility" in str(w.message)]
    assert found == []
    assert r.plausibility == []
    if system.startswith("leg") or system == "hdu-step-split":
        assert len(r.energy["bonds"]) == (3 if system == "hdu-step-split" else 6)
        assert r.energy["worst_rel_system"] < energy.DEFAULT_TOL
        assert r.energy["above_tolerance"] == []
