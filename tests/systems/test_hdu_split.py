"""hdu-step-split: the HDU of hdu-step as ServoValve + AsymmetricCylinder + VariableLoad at its
power bonds (components/variable_load/README.md, docs/energy.md).  Its parameters are hdu-step's
VariableLoadHDU set, its reference is hdu-step's monolithic one, and the co-simulation converges
to it at first order in the communication step, with its three bonds closing."""
from __future__ import annotations

import numpy as np
import pytest

from hydroleg.ssp.experiments.common import nrmse_pct, simulate
from hydroleg.ssp.references import hdu_system
from hydroleg.ssp.references.hdu_system import parameters, simulate_monolithic, split_as_hdu


def test_the_split_is_hdu_steps_parameter_set():
    split, mono = parameters(system="hdu-step-split"), parameters(system="hdu-step")
    assert split["hdu"].keys() == mono["hdu"].keys()
    for k, v in mono["hdu"].items():
        assert split["hdu"][k] == pytest.approx(v, rel=1e-15), k     # Ap from D_bore: to rounding
    assert split["controller"] == mono["controller"] and split["reference"] == mono["reference"]


def test_what_has_no_hdu_counterpart_is_refused_by_name():
    p = hdu_system.system_parameters(hdu_system.SYSTEMS_DIR / "hdu-step-split")
    with pytest.raises(ValueError, match=r"cyl\.d_rod = 0\.005.*cyl\.F_c = 30\.0"):
        split_as_hdu(p["valve"], {**p["cyl"], "F_c": 30.0, "d_rod": 0.005}, p["load"])
    with pytest.raises(ValueError, match=r"load\.L = 0\.06 \(needs 0\.05\)"):
        split_as_hdu(p["valve"], p["cyl"], {**p["load"], "L": 0.06})


def test_the_reference_carries_the_splits_connector_names():
    ref = simulate_monolithic(0.05, system="hdu-step-split")
    mono = simulate_monolithic(0.05, system="hdu-step")
    assert {"load.F_out", "load.x_F", "cyl.pA", "cyl.pB", "valve.xv", "valve.qA"} <= ref.keys()
    assert not any(k.startswith("hdu.") for k in ref)
    np.testing.assert_array_equal(ref["load.F_out"], mono["hdu.F_out"])
    np.testing.assert_array_equal(ref["cyl.pA"], mono["hdu.p1"])


def test_the_split_converges_to_the_monolithic_reference_at_first_order():
    """Gauss-Seidel at 0.5 and 0.25 ms: the coupling's zero-order hold is the only error
    (0.69 and 0.35 % measured), so halving the step halves it."""
    ref = simulate_monolithic(0.3, system="hdu-step-split")
    err = {}
    for h in (5e-4, 2.5e-4):
        r = simulate("hdu-step-split", {}, 0.3, h, "gauss-seidel").result
        err[h] = nrmse_pct(np.interp(ref["time"], r.time, r["load.F_out"]), ref["load.F_out"])
        if h == 2.5e-4:   # the default: the bonds close, the rod carries the work
            bonds = r.energy["bonds"]
            assert set(bonds) == {"port A", "port B", "rod"}
            assert r.energy["above_tolerance"] == [] and r.plausibility == []
            assert bonds["rod"]["energy_transferred_J"] > 0.5
            assert all(b["residual_rel"] < 1e-3 for b in bonds.values())
    assert err[2.5e-4] < 0.5
    assert 1.7 < err[5e-4] / err[2.5e-4] < 2.3
