"""The step controllers: the adaptive master's grid of step sizes (its Python reference,
tests/masters/oracle.py, which the C controller equals bit for bit: test_fast_path.py) and
ECCO's controller (ssp/masters/step_control.py), which does not quantise."""
import math

from oracle import StepController

from hydroleg.ssp.masters.step_control import EccoController

H_MAX = 2.5e-4


def test_free_steps_round_down_to_the_grid_and_steps_to_a_point_snap_to_it():
    c = StepController(1e-3 * H_MAX, H_MAX)
    grid = [H_MAX * 2 ** (-k / 4) for k in range(41)]
    for H in (2.4e-4, 1.3e-4, 1e-4, 3.3e-5, 1e-6):
        q = c.quantise(H)
        assert q <= H and q > H * 2 ** -0.25 * (1 - 1e-12)
        assert any(math.isclose(q, g, rel_tol=1e-14) for g in grid)
    assert c.quantise(1e-9) == c.hmin   # never below min_step
    # what is left to the next communication point differs from the step by t's rounding only
    t = 0.7
    rem = (t + H_MAX) - t
    assert rem != H_MAX and c.snap(rem) == H_MAX and c.snap(0.5 * rem) == 0.5 * H_MAX
    assert c.snap(1.1e-4) == 1.1e-4     # no grid size near it: as it is
    c.H = H_MAX
    assert c.first(rem) == (H_MAX, True)
    c.H = 1e-4
    assert c.first(rem) == (c.quantise(1e-4), False)
    c.H = 2e-4                          # a sliver would be left: two halves, on the grid
    assert c.first(rem) == (0.5 * H_MAX, False)
    assert c.reject(4.0, 0.5 * H_MAX, True) == c.quantise(0.5 * H_MAX * 0.45)


def test_ecco_controller_does_not_quantise():
    c = EccoController(1e-6, H_MAX)
    assert c.H == 0.1 * H_MAX           # ECCO_FIRST of max_step
    c.H = 1.0000001e-4
    assert c.first(1.0000001e-4) == (1.0000001e-4, True)
    c.H = 3.3e-5                        # off the adaptive master's grid: as it is
    assert c.first(H_MAX) == (3.3e-5, False)
    c.H = 2e-4                          # a sliver would be left: two halves
    assert c.first(H_MAX) == (0.5 * H_MAX, False)
