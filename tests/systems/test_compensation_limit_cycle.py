"""sweep-hdu-compensation's worst corner (its note WORST_POINTS, issue 27): a limit cycle of the
compensated loop from the load damping its model lacks, not a coupling artefact."""
import numpy as np
import pytest

import hydroleg
from hydroleg.ssp.experiments import sweep_compensation as sc

POINT = {"hdu.K0": 5e5, "compensator.K": 5e5, "hdu.M": 0.0, "hdu.Bp0": 2.5e4, "hdu.N": 5e10,
         "compensator.enabled": True}


def _oscillation(step=1e-3, master="gauss-seidel", Bp_model=2.5e4):
    r = hydroleg.simulate("hdu-compensation", stop=1.0, step=step, master=master,
                          params={**sc._fixed(sc.GRID_FREQ), **POINT, "compensator.Bp": Bp_model})
    w = r.time > 0.5
    F = r["hdu.F_out"][w]
    spec = np.abs(np.fft.rfft(F - F.mean(), 8192))
    f = np.fft.rfftfreq(8192, r.time[1] - r.time[0])
    return float(np.ptp(F)), float(f[1 + np.argmax(spec[1:])])


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_the_worst_corner_is_a_limit_cycle_the_missing_damping_makes():
    for step, master in ((1e-3, "gauss-seidel"), (2.5e-4, "gauss-seidel"), (1e-3, "iterative")):
        pp, f = _oscillation(step, master)
        assert pp > 3000.0 and 15.0 < f < 25.0, (step, master, pp, f)    # ~4.3 kN at ~20 Hz, every way
    # told the damping at the 2 mm stroke (Bp0 + N x^2 / 2), the loop tracks the 3 Hz sine (1 kN p-p)
    pp, f = _oscillation(Bp_model=2.5e4 + 5e10 * 0.5 * 0.002 ** 2)
    assert pp < 1200.0 and abs(f - sc.GRID_FREQ) < 0.5, (pp, f)
