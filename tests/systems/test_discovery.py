"""Discovery (ssp/discovery.py, `hydroleg systems`, `hydroleg params`): for every shipped system
what the tool says exists agrees with what a run uses (Simulation) and with the FMUs' model
descriptions; unknown names are refused with the closest ones."""
import subprocess
import sys

import pytest

from hydroleg.ssp import discovery, packing
from hydroleg.ssp.archive import open_ssp
from hydroleg.ssp.experiments import REGISTRY
from hydroleg.ssp.master import Simulation
from hydroleg.ssp.names import first_sentence
from hydroleg.ssp.reader import SSPError, read_ssd

SYSTEMS = packing.names()


def test_first_sentence_keeps_abbreviations_parentheses_and_wrapped_lines():
    assert first_sentence("A step, e.g. of 1 kN.  Then more.") == "A step, e.g. of 1 kN."
    assert first_sentence("Split (paper 002, Fig. 5).\nMore.") == "Split (paper 002, Fig. 5)."
    assert first_sentence("no full stop,\n  wrapped\n\nsecond paragraph.") == "no full stop, wrapped"


def test_every_shipped_system_is_listed_with_its_components_and_defaults():
    infos = {s.name: s for s in discovery.systems(REGISTRY)}
    assert sorted(infos) == SYSTEMS
    for name, info in infos.items():
        src = read_ssd(packing.SOURCES / name, source_tree=True)
        assert info.description and info.description == first_sentence(src.description)
        assert not info.description.endswith((",", "(", " and", " the")), info.description
        assert [c for c, _ in info.components] == [c.name for c in src.components]
        d = packing.defaults(name)
        assert (info.stop, info.step, info.master) == (d.stop, d.step, d.master)
        assert set(info.experiments) == {n for n, e in REGISTRY.items() if e.system == name}
    assert "hdu-step" in infos["hdu-step"].experiments


@pytest.mark.parametrize("name", SYSTEMS)
def test_parameters_of_a_system_are_the_values_a_run_uses(name):
    rows = {r.name: r for r in discovery.parameters(name)}
    with open_ssp(packing.ssp_path(name)) as folder:
        system = read_ssd(folder)
        sim = Simulation(system)
        for u in sim.units:
            for v in u.md.modelVariables:
                if v.causality != "parameter":
                    continue
                r = rows[f"{u.name}.{v.name}"]
                assert (r.unit, r.description) == (v.unit or "", v.description or "")
                if v.name in sim.parameter_values[u.name]:
                    assert r.value == sim.parameter_values[u.name][v.name]
                    sp = u.comp.system_bound.get(v.name)
                    assert r.origin == (f"system parameter {sp}" if sp else u.comp.parameter_origin[v.name])
                else:
                    assert r.origin == "FMU default"
        for sp, value in system.parameters.items():
            assert rows[sp].value == value and rows[sp].unit == "Pa" and "sets" in rows[sp].origin


@pytest.mark.parametrize("name", SYSTEMS)
def test_signals_of_a_system_name_what_they_connect(name):
    inputs = {r.name: r for r in discovery.signals(name, "input")}
    outputs = {r.name: r for r in discovery.signals(name, "output")}
    system = read_ssd(packing.SOURCES / name, source_tree=True)
    for c in system.connections:
        a, b = f"{c.start_element}.{c.start_connector}", f"{c.end_element}.{c.end_connector}"
        assert f"<- {a}" in inputs[b].origin
        if a in outputs:
            assert f"-> {b}" in outputs[a].origin


def test_an_fmu_and_an_archive_by_path(tmp_path):
    from hydroleg.fmus import build
    rows = discovery.parameters(str(build.FMU_DIR / "ServoValve.fmu"))
    ka = next(r for r in rows if r.name == "ServoValve.Ka")
    assert ka.value == pytest.approx(0.009) and ka.unit == "A/V" and ka.origin == "FMU default" and ka.low == 0.0
    by_path = discovery.parameters(str(packing.ssp_path("hdu-step")), "hdu")
    assert by_path == discovery.parameters("hdu-step", "hdu")


def test_unknown_system_and_component_are_refused_with_the_closest_names():
    with pytest.raises(SSPError, match="did you mean hdu-step"):
        discovery.parameters("hdu-stp")
    with pytest.raises(SSPError, match="unknown component 'hdx'.*did you mean hdu"):
        discovery.parameters("hdu-step", "hdx")


def test_the_commands_print_and_point_at_each_other():
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "hydroleg.ssp.cli", *args], capture_output=True, text=True)
    out = cli("systems")
    assert out.returncode == 0 and all(f"\n{n}\n" in f"\n{out.stdout}" for n in SYSTEMS)
    assert "hydroleg params" in out.stdout and "hydroleg list" in out.stdout
    assert "hydroleg systems" in cli("list").stdout
    p = cli("params", "hdu-step", "hdu", "--inputs")
    assert p.returncode == 0 and "hdu.u" in p.stdout and "<- controller.u" in p.stdout
    bad = cli("params", "hdu-stp")
    assert bad.returncode == 2 and "did you mean hdu-step" in bad.stderr
