"""What a user's tool sees: schema-valid modelDescriptions with units and ranges, sane archives."""
import math
import zipfile
from pathlib import Path

import fmpy
import pytest
from fmpy import read_model_description
from lxml import etree

from hydroleg.fmus import build, table
from hydroleg.ssp import packing
from hydroleg.ssp.archive import open_ssp
from hydroleg.ssp.reader import read_ssd

MODELS = [(d, next(d.glob("*.toml"))) for d in build.component_dirs()]
FMI2_XSD = Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"
SSP_XSD = Path(fmpy.__file__).parent / "ssp" / "schema"


@pytest.mark.parametrize("comp,toml", MODELS, ids=[m[1].stem for m in MODELS])
def test_model_description_is_valid_and_carries_the_table(comp, toml):
    t = table.load(toml)
    fmu = build.FMU_DIR / f"{t.model}.fmu"
    with zipfile.ZipFile(fmu) as z:
        xml = z.read("modelDescription.xml")
        names = z.namelist()
    schema = etree.XMLSchema(etree.parse(str(FMI2_XSD)))
    doc = etree.fromstring(xml)
    assert schema.validate(doc), schema.error_log
    md = read_model_description(fmu, validate=True)
    assert md.coSimulation.modelIdentifier == t.model
    assert md.coSimulation.canGetAndSetFMUstate and not md.coSimulation.needsExecutionTool
    units = {u.name for u in md.unitDefinitions}
    mvars = {v.name: v for v in md.modelVariables}
    for v in t.variables:
        mv = mvars[v.name]
        assert mv.description == v.description
        assert mv.causality == {"parameters": "parameter", "inputs": "input", "outputs": "output",
                                "calculated": "calculatedParameter"}[v.section]
        if v.type == "Real":
            assert mv.unit == v.unit and v.unit in units
            if v.section == "parameters":
                assert float(mv.start) == v.start
                if math.isfinite(v.lo):
                    assert float(mv.min) == v.lo
    # SI base units where FMI can say them (integer exponents)
    for u in md.unitDefinitions:
        from hydroleg.fmus.units import base_unit
        exps = base_unit(u.name)
        if exps is not None:
            assert u.baseUnit is not None, u.name
            for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                assert getattr(u.baseUnit, k) == exps.get(k, 0), (u.name, k)
    # one binary per shipped platform, the C core in resources, no platform without its core
    assert f"binaries/linux64/{t.model}.so" in names and f"binaries/linux64/{t.model}_pythonfmu.so" in names
    assert not any(n.startswith("binaries/win64") for n in names)
    assert any(n.startswith(f"resources/{t.model}_core_") and n.endswith(".so") for n in names)


def test_every_table_parameter_has_unit_range_and_description():
    for _, toml in MODELS:
        for v in table.load(toml).parameters:
            assert v.unit and v.description and v.range_text and v.in_range(v.start), (toml, v.name)


def test_unit_strings_map_to_si_base_units():
    from hydroleg.fmus.units import base_unit
    assert base_unit("Pa") == {"kg": 1, "m": -1, "s": -2}
    assert base_unit("N.s/m") == {"kg": 1, "s": -1}
    assert base_unit("m3/(s.Pa)") == {"m": 4, "s": 1, "kg": -1}
    assert base_unit("V/N") == {"m": 1, "s": -1, "A": -1}
    assert base_unit("1") == {} and base_unit("V/V") == {}
    assert base_unit("m2/(s.Pa0.5)") is None          # fractional: named only
    with pytest.raises(ValueError, match="unknown symbol"):
        base_unit("furlong/s")


def test_table_rejects_bad_entries(tmp_path):
    bad = tmp_path / "Bad.toml"
    bad.write_text('model = "Bad"\n[parameters]\nx = { start = -1.0, unit = "m", range = "(0, inf)", description = "d" }\n')
    with pytest.raises(ValueError, match="outside"):
        table.load(bad)
    bad.write_text('model = "Bad"\n[parameters]\nx = { start = 1.0, unit = "m", range = "0..1", description = "d" }\n')
    with pytest.raises(ValueError, match="bad range"):
        table.load(bad)
    bad.write_text('model = "Bad"\n[parameters]\nx = { start = 1.0, range = "[0, 1]", description = "d" }\n')
    with pytest.raises(ValueError, match="unit"):
        table.load(bad)
    bad.write_text('model = "Bad"\n[parameters]\nx = { start = 1.0, unit = "m", hold = "start", description = "d" }\n')
    with pytest.raises(ValueError, match="only inputs take hold"):
        table.load(bad)
    bad.write_text('model = "Bad"\n[inputs]\nx = { unit = "m", hold = "end", description = "d" }\n')
    with pytest.raises(ValueError, match="only inputs take hold"):
        table.load(bad)


def test_start_of_step_inputs_are_declared_in_both_builds_modeldescriptions():
    """The cylinder's rod position and velocity are start-of-step values (hold = "start"): both
    FMUs say so in FMI 2.0 VendorAnnotations, which the iterative master reads; FMUs without
    the annotation declare none."""
    from hydroleg.fmus import paths
    from hydroleg.fmus.model_description import start_of_step_inputs
    declared = {table.load(toml).model: set(table.load(toml).start_of_step_inputs) for _, toml in MODELS}
    assert declared["AsymmetricCylinder"] == {"x_piston", "v_piston", "F_hold"}
    assert declared["ServoValve"] == {"q_hold"}     # read only at the steady start (issue 25)
    assert all(not v for k, v in declared.items() if k not in ("AsymmetricCylinder", "ServoValve"))
    for model, names in declared.items():
        assert start_of_step_inputs(build.FMU_DIR / f"{model}.fmu") == names
        assert start_of_step_inputs(paths.NATIVE_DIR / "fmi2" / f"{model}.fmu") == names


@pytest.mark.parametrize("name", packing.names())
def test_ssp_sources_validate_and_match_the_fmus(name):
    ssd_schema = etree.XMLSchema(etree.parse(str(SSP_XSD / "SystemStructureDescription.xsd")))
    ssv_schema = etree.XMLSchema(etree.parse(str(SSP_XSD / "SystemStructureParameterValues.xsd")))
    src = packing.SOURCES / name
    assert ssd_schema.validate(etree.parse(str(src / "SystemStructure.ssd"))), ssd_schema.error_log
    for ssv in src.glob("*.ssv"):
        assert ssv_schema.validate(etree.parse(str(ssv))), (ssv, ssv_schema.error_log)
    with open_ssp(packing.ssp_path(name)) as folder:
        system = read_ssd(folder)
        connected = {(c.end_element, c.end_connector) for c in system.connections}
        for comp in system.components:
            md = read_model_description(str(Path(folder) / comp.source))
            mvars = {v.name: v for v in md.modelVariables}
            for k in comp.connectors:
                assert mvars[k.name].causality == k.kind, (comp.name, k.name)
                if k.kind == "input":
                    assert (comp.name, k.name) in connected   # every input connected
            for p in comp.parameter_values:
                assert mvars[p].causality == "parameter", (comp.name, p)


def test_fmpy_runs_our_fmus_on_their_own():
    r = fmpy.simulate_fmu(str(build.FMU_DIR / "VariableLoadHDU.fmu"), stop_time=0.05, output_interval=1e-3,
                          start_values={"u": 0.5, "variable_load": False}, output=["F_out", "x_piston"])
    assert r["F_out"][-1] > 100.0


def test_make_cross_tools_installs_what_the_build_says_each_platform_needs():
    """`make cross-tools` (Makefile CROSS_PACKAGES) installs exactly the packages
    fmus/native.py CROSS_PACKAGES names, and `hydroleg build`'s last line tells a machine
    without them which platforms it left out and how to get them."""
    import re
    from pathlib import Path

    from hydroleg.fmus import native
    text = (Path(__file__).resolve().parents[2] / "Makefile").read_text()
    make = set(re.search(r"^CROSS_PACKAGES := (.*)$", text, re.M).group(1).split())
    assert make == {p for pkgs in native.CROSS_PACKAGES.values() for p in pkgs}
    assert set(native.CROSS_PACKAGES) == set(native.PLATFORMS) - {"x86_64-linux"}
    line = native.platform_report(["x86_64-linux"])
    assert line.startswith("native platforms: linux64 (not built: win64 needs gcc-mingw-w64-x86-64 wine64; ")
    assert "aarch64-linux needs" in line and "make cross-tools" in line
    assert native.platform_report(list(native.PLATFORMS)) == "native platforms: linux64, win64, aarch64-linux"
