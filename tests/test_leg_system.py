"""The leg-position SSP: ten FMUs, transmission-line valve-cylinder coupling, PID per joint."""
import math

import numpy as np
import pytest

from ssp import systems
from ssp.archive import open_ssp
from ssp.master import Simulation
from ssp.reader import read_ssd

H = 2.5e-4   # the step its transmission lines are sized for (0.5 ms chatters)


@pytest.fixture(scope="module")
def run():
    with open_ssp(systems.ssp_path("leg-position")) as folder:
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
