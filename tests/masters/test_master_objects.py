"""Masters as objects with their own options (ssp/masters/base.py, the registry's create), the
run wired by Simulation.prepare (ssp/masters/prepared.py), the signal layout's connection
queries, and the experiments' RunContext (no module state between two contexts)."""
from __future__ import annotations

import numpy as np
import pytest

from hydroleg.ssp import packing
from hydroleg.ssp.archive import open_ssp
from hydroleg.ssp.master import MASTERS, Simulation, create
from hydroleg.ssp.masters import MODES, algorithm_class
from hydroleg.ssp.masters.adaptive import Adaptive
from hydroleg.ssp.masters.jacobi import Jacobi, Multirate
from hydroleg.ssp.reader import read_ssd


@pytest.fixture(scope="module")
def sim():
    with open_ssp(packing.ssp_path("hdu-step")) as folder:
        yield Simulation(read_ssd(folder))


def test_each_master_declares_its_options_with_defaults():
    takes = {n: algorithm_class(n).OPTIONS for n in MASTERS + MODES}
    assert takes == {"jacobi": (), "gauss-seidel": ("order",), "multirate": ("multipliers",),
                     "iterative": ("order", "rtol", "atol", "max_iterations"),
                     "adaptive": ("order", "rtol", "atol", "min_step", "max_step", "coupling"),
                     "ecco": ("rtol", "atol", "min_step", "max_step")}
    assert (create("iterative").options.rtol, create("iterative").options.max_iterations) == (1e-8, 30)
    assert (Adaptive().options.rtol, Adaptive().options.atol) == (1e-3, 1e-6)
    assert create("ecco", rtol=1).options.rtol == 1.0 and create("adaptive", rtol=None).given == {}


def test_a_foreign_or_bad_option_is_refused_at_construction_naming_the_master():
    with pytest.raises(ValueError, match=r"jacobi master: rtol is not an option of it \(its options: none\); "
                                         r"rtol applies to the iterative, adaptive and ecco masters"):
        Jacobi(rtol=1e-3)
    with pytest.raises(ValueError, match=r"ecco master: coupling .*its options: rtol, atol, min_step, max_step"):
        create("ecco", coupling="jacobi")
    with pytest.raises(ValueError, match="multirate master: multiplier of 'hdu' must be an integer >= 1"):
        Multirate(multipliers={"hdu": 0})
    with pytest.raises(ValueError, match="adaptive master: coupling must be one of"):
        Adaptive(coupling="newton")
    with pytest.raises(ValueError, match="iterative master: max_iterations"):
        create("iterative", max_iterations=0)
    with pytest.raises(ValueError, match="gauss-seidel master: order must be a list"):
        create("gauss-seidel", order="hdu")


def test_a_master_object_runs_as_its_name_with_the_same_options(sim):
    by_name = sim.run(0.05, 1e-3, "adaptive", rtol=1e-4)
    obj = Adaptive(rtol=1e-4)
    by_object = sim.run(0.05, 1e-3, obj)
    again = sim.run(0.05, 1e-3, obj)        # one object, two runs
    assert np.array_equal(by_name.data, by_object.data) and np.array_equal(by_object.data, again.data)
    assert by_name.stats == by_object.stats == again.stats
    assert by_object.meta["master"] == "adaptive" and by_object.meta["master_options"] == {"rtol": 1e-4}
    with pytest.raises(ValueError, match="give them to its constructor"):
        sim.run(0.05, 1e-3, obj, rtol=1e-3)


def test_the_systems_master_and_options_apply_without_a_master(sim):
    r = sim.run(0.05, 1e-3)
    assert r.meta["master"] == sim.system.defaults.master == "gauss-seidel"
    assert r.meta["master_options"] == dict(sim.system.defaults.options)


def test_prepare_wires_the_run_and_its_phases_give_runs_result(sim):
    whole = sim.run(0.05, 1e-3, "jacobi")
    run = sim.prepare(0.05, 1e-3, "jacobi")
    assert [u.name for u in run.units] == [u.name for u in sim.units] and run.grid.n_steps == 50
    assert all(u.instance is None for u in sim.units)         # nothing loaded before start
    try:
        run.start()
        run.advance(20)
        assert run.k == 20
        run.advance()
        res = run.finish()
    finally:
        run.close()
    run.close()                                               # once
    assert all(u.instance is None for u in sim.units)
    assert np.array_equal(res.data, whole.data) and res.stats == whole.stats
    with pytest.raises(RuntimeError):
        run.start()


def test_the_layout_answers_the_connection_queries(sim):
    run = sim.prepare(0.05, 1e-3, "jacobi")
    layout = run.layout
    assert layout.is_output("hdu", "F_out") and layout.is_real("hdu", "F_out")
    assert not layout.is_output("hdu", "u")
    fed = {layout.slot[src] for src in layout.feeds.values()
           if sim.unit(src[0]).comp.connector(src[1]).kind == "output"}
    assert layout.coupling_outputs() == sorted(fed)
    run.close()


def test_two_run_contexts_share_nothing(tmp_path):
    from hydroleg.ssp.experiments import RunContext, Sweeps
    a, b = RunContext(tmp_path / "a"), RunContext(tmp_path / "b", build="native", master_options={"rtol": 1e-4},
                                                  sweeps=Sweeps(full=True))
    with a.studied():
        a.simulate("hdu-step", {}, 0.02, 1e-3, "gauss-seidel")
    b.simulate("hdu-step", {}, 0.02, 1e-3, "iterative")
    assert (len(a.trust.checked), len(a.trust.studied)) == (0, 1)
    assert (len(b.trust.checked), len(b.trust.studied)) == (1, 0)
    assert a.options_for("iterative") == {} and b.options_for("iterative") == {"rtol": 1e-4}
    assert b.options_for("jacobi") == {} and b.ssp_path("hdu-step") == packing.ssp_path("hdu-step", "native")
    with pytest.raises(TypeError):
        b.master_options["atol"] = 1.0
