"""The leg-position SSP: ten FMUs, transmission-line valve-cylinder coupling, PID per joint."""
import math

import numpy as np
import pytest

from hydroleg.ssp import packing
from hydroleg.ssp.archive import open_ssp
from hydroleg.ssp.master import Simulation
from hydroleg.ssp.reader import read_ssd

H = 2.5e-4   # the step its transmission lines are sized for (0.5 ms chatters)


@pytest.fixture(scope="module")
def run():
    with open_ssp(packing.ssp_path("leg-position")) as folder:
        return Simulation(read_ssd(folder)).run(0.8, H, master="jacobi")


def test_leg_starts_at_rest_in_equilibrium(run):
    t = run.time
    before = t < 0.099                       # the step references start at 0.1 s
    for j in ("hip", "knee"):
        assert np.ptp(run[f"leg.q_{j}"][before]) < 2e-3, j   # cylinder start pressures hold the leg


def test_joints_follow_the_step_references(run):
    for j in ("hip", "knee"):
        q, ref = run[f"leg.q_{j}"], run[f"ref_{j}.y"]
        step = ref[-1] - ref[0]
        assert abs(step) == pytest.approx(math.radians(20), rel=1e-9)
        assert abs(q[-1] - ref[-1]) < 0.3 * abs(step), j     # on its way to the reference


def test_transmission_lines_carry_consistent_flows(run):
    """Line at the valve end and at the chamber end: the same oil, delayed by one step."""
    for j in ("hip", "knee"):
        qv, qc = run[f"valve_{j}.qA"], run[f"cyl_{j}.qA_line"]
        vol_valve = np.sum(qv[:-1]) * H
        vol_cyl = np.sum(qc[1:]) * H
        assert vol_cyl == pytest.approx(vol_valve, rel=0.05, abs=1e-8), j


def test_pressures_stay_physical(run):
    for j in ("hip", "knee"):
        for c in ("pA", "pB"):
            p = run[f"cyl_{j}.{c}"]
            assert p.min() >= 0.0 and p.max() < 10 * 16e6, (j, c)


def test_multirate_master_equals_jacobi_for_sampled_components():
    """filter and PIDs (Ts = 1 ms) step every 4th point in multirate: same outputs, bit for bit."""
    with open_ssp(packing.ssp_path("leg-position")) as folder:
        system = read_ssd(folder)
        assert {c.name: c.step_multiplier for c in system.components}["pid_hip"] == 4   # SSD annotation
        a = Simulation(system).run(0.2, H, master="jacobi")
        b = Simulation(system).run(0.2, H, master="multirate")
        ones = Simulation(system).run(0.2, H, master="multirate",
                                      multipliers={c.name: 1 for c in system.components})
        with pytest.raises(ValueError, match="multiplier"):
            Simulation(system).run(0.2, H, master="multirate", multipliers={"pid_hip": 0})
        with pytest.raises(ValueError, match="not a multiple"):
            Simulation(system).run(0.2 + H, H, master="multirate")
        # an FMU that is not sampled at 4 x H (the leg) would differ: the annotation is a claim about the model
        c = Simulation(system).run(0.2, H, master="multirate", multipliers={"leg": 2})
    outputs = [i for i, n in enumerate(a.columns)
               if any(n == f"{c.name}.{k.name}" and k.kind == "output" for c in system.components for k in c.connectors)]
    assert np.array_equal(a.data[:, outputs], b.data[:, outputs])
    assert np.array_equal(a.data, ones.data)
    assert not np.array_equal(a.data[:, outputs], c.data[:, outputs])
