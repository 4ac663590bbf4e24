"""hydroleg.ssp.builder: the walk-through of docs/build-a-system.md (built, validated, run in our
master, the CLI and libcosim), the shipped systems its scripts write, what it refuses."""
import dataclasses
import math
import re
import shlex
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import pytest
from fmpy import read_model_description
from lxml import etree

from hydroleg.fmus import build
from hydroleg.ssp import builder, packing
from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.reader import SSPError, read_ssd

from helpers import ROOT

DOC = ROOT / "docs" / "build-a-system.md"
XSD = Path(fmpy.__file__).parent / "ssp" / "schema"
BLOCK = re.compile(r"^```(python|sh)\n(.*?)^```", re.S | re.M)


def _command(line: str) -> list[str]:
    args = shlex.split(line, comments=True)
    if args[0] == "hydroleg":
        return [str(Path(sys.executable).parent / "hydroleg"), *args[1:]]
    assert args[0] == "python", line
    return [sys.executable, *args[1:]]


def _has_libcosim() -> bool:
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        return False
    return True


def test_the_walk_through_builds_validates_and_runs(tmp_path, monkeypatch):
    """Every python block of docs/build-a-system.md in one namespace, every command of its sh
    blocks, in order, in a fresh folder; the blocks' own asserts check the physics (tracking,
    the held knee, the energy residual) and libcosim against our master."""
    monkeypatch.chdir(tmp_path)
    blocks = BLOCK.findall(DOC.read_text())
    assert len(blocks) >= 8
    scope: dict = {"__name__": "walk_through"}
    for kind, code in blocks:
        if "libcosim" in code and not _has_libcosim():
            pytest.skip("libcosimpy is not installed: the walk-through ran up to its libcosim part")
        if kind == "python":
            exec(compile(code, str(DOC), "exec"), scope)
            continue
        for line in code.splitlines():
            if line.strip() and not line.startswith("#"):
                p = subprocess.run(_command(line), capture_output=True, text=True, timeout=300)
                assert p.returncode == 0, (line, p.stdout[-2000:], p.stderr[-2000:])
    archive = tmp_path / "my-joint.ssp"
    _assert_valid(archive)
    system = read_ssd(_extracted(archive, tmp_path / "x"))
    assert [b.name for b in system.power_bonds] == ["line A", "line B", "rod"]
    assert system.parameters == {"ps": 16e6, "p0": 1e5}
    assert dict(system.component("cyl").system_bound) == {"ps": "ps", "p0": "p0"}
    assert system.component("pid").sampled and system.defaults.annotated
    assert (tmp_path / "my-joint.csv").exists() and (tmp_path / "libcosim.csv").exists()


def _extracted(archive: Path, folder: Path) -> Path:
    folder.mkdir()
    with zipfile.ZipFile(archive) as z:
        z.extractall(folder)
    return folder


def _assert_valid(archive: Path) -> None:
    ssd = etree.XMLSchema(etree.parse(str(XSD / "SystemStructureDescription.xsd")))
    ssv = etree.XMLSchema(etree.parse(str(XSD / "SystemStructureParameterValues.xsd")))
    with zipfile.ZipFile(archive) as z:
        names = z.namelist()
        assert ssd.validate(etree.fromstring(z.read("SystemStructure.ssd"))), ssd.error_log
        for n in names:
            if n.endswith(".ssv"):
                assert ssv.validate(etree.fromstring(z.read(n))), (n, ssv.error_log)
    assert {"resources/ServoValve.fmu", "resources/system.ssv", "resources/pid.ssv"} <= set(names)


# -- the shipped systems made by scripts ------------------------------------------------------------
def _summary(system) -> dict:
    d = dataclasses.asdict(system)
    d.pop("root")
    return d


@pytest.mark.parametrize("name", sorted(builder.scripts()))
def test_a_script_writes_what_its_shipped_system_reads_as(tmp_path, name):
    """Components (connectors, parameter values and their origins, system bindings, annotations),
    system parameters, connections, bonds and defaults as read_ssd reads them: equal."""
    builder.scripted(name).write_source(tmp_path)
    assert _summary(read_ssd(tmp_path, source_tree=True)) == _summary(read_ssd(packing.SOURCES / name, source_tree=True))


def test_every_shipped_system_is_made_by_a_script():
    assert sorted(builder.scripts()) == packing.names()
    assert len(packing.names()) == 12


def test_the_leg_systems_share_their_parts():
    """The eight leg systems take valves, cylinders, lines, leg and bonds from one module."""
    legs = [n for n in builder.scripts() if n.startswith("leg-")]
    assert len(legs) == 8
    for name in legs:
        assert "from hydroleg.ssp.systems import leg_parts" in builder.scripts()[name].read_text(), name
        system = read_ssd(packing.SOURCES / name, source_tree=True)
        assert [b.name for b in system.power_bonds] == ["hip line A", "hip line B", "hip rod",
                                                       "knee line A", "knee line B", "knee rod"], name
        assert system.parameters == {"ps": 16e6, "p0": 1e5, "beta_eff": 8e8}, name


def test_the_scripted_sources_are_in_sync():
    assert builder.out_of_sync() == {}, "run python -m hydroleg.ssp.builder regenerate"
    p = subprocess.run([sys.executable, "-m", "hydroleg.ssp.builder", "regenerate", "--check"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr


def test_regenerate_writes_into_a_folder_and_reports_what_changed(tmp_path):
    assert builder.regenerate(["hdu-step"], into=tmp_path) == {"hdu-step": ["SystemStructure.ssd", "controller.ssv",
                                                                          "hdu.ssv", "reference.ssv", "system.ssv"]}
    (tmp_path / "hdu-step" / "stale.ssv").write_text("x")
    assert builder.regenerate(["hdu-step"], into=tmp_path) == {"hdu-step": ["stale.ssv"]}   # removed
    assert not (tmp_path / "hdu-step" / "stale.ssv").exists()
    for f in (tmp_path / "hdu-step").iterdir():
        assert f.read_bytes() == (packing.SOURCES / "hdu-step" / f.name).read_bytes()


# -- what the builder knows of the FMUs -------------------------------------------------------------
@pytest.mark.parametrize("model", builder.library_models())
def test_a_library_models_variables_are_its_fmus(model):
    """The ports the builder takes from a component's table are its FMU's modelDescription."""
    ours = builder.model(model).ports
    md = {v.name: v for v in read_model_description(str(build.FMU_DIR / f"{model}.fmu")).modelVariables}
    assert list(ours) == list(md)
    for name, port in ours.items():
        v = md[name]
        assert (port.causality, port.type) == (v.causality, v.type), name
        if v.min is not None:
            assert port.lo == float(v.min), name
        if v.max is not None:
            assert port.hi == float(v.max), name


def test_the_masters_the_builder_accepts_are_the_masters():
    from hydroleg.ssp.masters import MASTERS, MODES
    assert builder.MASTER_NAMES == MASTERS + MODES


GAIN = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Gain(Fmi2Slave):
    description = "y = k u"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k, self.u, self.y = 2.0, 0.0, 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.y = self.k * self.u
        return True
'''


def test_a_third_party_fmu_by_path_runs_beside_ours(tmp_path):
    import numpy as np
    from pythonfmu.builder import FmuBuilder
    from hydroleg.ssp.master import simulate_ssp
    (tmp_path / "Gain.py").write_text(GAIN)
    fmu = Path(FmuBuilder.build_FMU(str(tmp_path / "Gain.py"), dest=str(tmp_path / "vendor")))
    b = SystemBuilder("gain", "ours and theirs")
    b.component("src", "SignalSource", {"offset": 1.0, "sine_amplitude": 0.5, "sine_freq": 2.0})
    b.component("gain", fmu, {"k": 3.0})
    b.connect("src.y", "gain.u").default_experiment(stop=0.2, step=0.01, master="jacobi")
    with pytest.raises(SSPError, match="unknown parameter 'kk' of component 'g2' \\(Gain\\); did you mean k"):
        b.component("g2", fmu, {"kk": 1.0})
    with pytest.raises(SSPError, match="parameter g3.k \\(Gain\\) is Real, got str"):
        b.component("g3", fmu, {"k": "3"})
    path = b.write_ssp(tmp_path / "gain.ssp")
    with zipfile.ZipFile(path) as z:
        assert "resources/Gain.fmu" in z.namelist()
    r = simulate_ssp(str(path))
    assert np.allclose(r["gain.y"][1:], 3.0 * np.interp(r.time[1:] - 0.01, r.time, r["src.y"]))


# -- round trip of everything the builder writes --------------------------------------------------
def test_every_annotation_and_type_reads_back(tmp_path):
    b = SystemBuilder("all", "every feature")
    b.component("ref", "SignalSource", {"step_height": 1.0}, connectors=["y"])
    b.component("pid", "PID", {"derivative_on_measurement": False, "Ts": 0.002}, sampled=True, multiplier=4)
    b.component("leg", "LegMechanics")
    b.connect("ref.y", "pid.q_ref").connect("leg.q_hip", "pid.q_meas", delay_line=True)
    b.connect("leg.lever_hip_min", "pid.dq_meas")           # a calculated parameter as a source
    b.system_parameter("g", 9.0, "m/s2", "gravity", binds=["leg.g"])
    b.default_experiment(stop=0.1, step=0.001, master="adaptive", options={"rtol": 1e-4, "coupling": "jacobi"})
    s = b.read()
    assert s.component("pid").step_multiplier == 4 and s.component("pid").sampled
    assert s.component("pid").parameter_values == {"derivative_on_measurement": False, "Ts": 0.002}
    assert [c.name for c in s.component("ref").connectors] == ["y"]
    assert s.component("leg").connector("lever_hip_min").kind == "calculatedParameter"
    assert [c.delay_line for c in s.connections] == [False, True, False]
    assert s.parameters == {"g": 9.0} and s.component("leg").parameter_values["g"] == 9.0
    assert (s.defaults.master, s.defaults.step, s.defaults.stop, s.defaults.options) == \
        ("adaptive", 0.001, 0.1, {"rtol": 1e-4, "coupling": "jacobi"})
    b.write_source(tmp_path / "src")
    assert sorted(p.name for p in (tmp_path / "src").iterdir()) == \
        ["SystemStructure.ssd", "leg.ssv", "pid.ssv", "ref.ssv", "system.ssv"]
    assert b"<ssv:Parameters>\n  </ssv:Parameters>" in (tmp_path / "src" / "leg.ssv").read_bytes()  # own set first
    native = b.write_ssp(tmp_path / "all.ssp", build="native")
    with zipfile.ZipFile(native) as z:
        assert z.read("resources/PID.fmu") == (packing.fmu_dir("native") / "PID.fmu").read_bytes()
        assert b'name="g"><ssv:Real value="9.0"/>' in z.read("resources/leg.ssv")   # for libcosim (packing.pack)


# -- what it refuses ---------------------------------------------------------------------------------
def _joint() -> SystemBuilder:
    b = SystemBuilder("j", "a joint")
    b.component("ref", "SignalSource")
    b.component("pid", "PID")
    b.component("valve", "ServoValve", {"tlm": True})
    b.component("cyl", "AsymmetricCylinder")
    b.component("leg", "LegMechanics")
    return b


REFUSED = [
    ("unknown model", lambda b: b.component("x", "ServoValv"),
     r"unknown model 'ServoValv' \(a model of this library, or the path of an .fmu\); did you mean ServoValve\?"),
    ("missing FMU", lambda b: b.component("x", "nowhere/Their.fmu"), r"FMU nowhere/Their.fmu not found"),
    ("unknown parameter", lambda b: b.component("x", "PID", {"Kpp": 1.0}),
     r"unknown parameter 'Kpp' of component 'x' \(PID\); did you mean Kp\? The parameters: Kp, Ki"),
    ("out of range", lambda b: b.component("x", "AsymmetricCylinder", {"D_bore": 2.0}),
     r"parameter x.D_bore \(AsymmetricCylinder\) = 2.0 is outside its range \(0, 1\] m$"),
    ("open bound", lambda b: b.component("x", "AsymmetricCylinder", {"D_bore": 0.0}), r"outside its range \(0, 1\]"),
    ("wrong type", lambda b: b.component("x", "PID", {"init_steady": "yes"}),
     r"parameter x.init_steady \(PID\) is Boolean, got str 'yes'"),
    ("bool for a Real", lambda b: b.component("x", "PID", {"Kp": True}), r"x.Kp \(PID\) is Real, got bool"),
    ("a signal as parameter", lambda b: b.component("x", "PID", {"u": 1.0}), r"x.u \(PID\) is an output, not a parameter"),
    ("calculated parameter", lambda b: b.component("x", "AsymmetricCylinder", {"Ap": 1e-4}),
     r"x.Ap \(AsymmetricCylinder\) is a calculated parameter .*set the parameters it is calculated from"),
    ("component twice", lambda b: b.component("pid", "PID"), r"component 'pid' added twice"),
    ("bad name", lambda b: b.component("a.b", "PID"), r"component name 'a.b'"),
    ("unknown connector", lambda b: b.connect("ref.yy", "pid.q_ref"), r"unknown connector 'yy' of component 'ref'.*did you mean y\?"),
    ("unknown component", lambda b: b.connect("reff.y", "pid.q_ref"), r"unknown component 'reff'.*did you mean ref\?"),
    ("two outputs", lambda b: b.connect("ref.y", "leg.q_hip"),
     r"connection ref.y -> leg.q_hip: leg.q_hip is an output, not an input"),
    ("from an input", lambda b: b.connect("pid.q_ref", "pid.q_meas"), r"pid.q_ref is an input; a connection starts at an output"),
    ("an input twice", lambda b: b.connect("ref.y", "pid.q_ref").connect("leg.q_hip", "pid.q_ref"),
     r"input pid.q_ref is connected twice: from ref.y and from leg.q_hip"),
    ("types differ", lambda b: b.connect("valve.tlm", "pid.q_ref"), r"the types differ \(valve.tlm is Boolean, pid.q_ref is Real\)"),
    ("binding a missing parameter", lambda b: b.system_parameter("ps", 16e6, "Pa", binds=["valve.pss"]),
     r"^system parameter 'ps' binds valve.pss: unknown parameter 'pss' of component 'valve' \(ServoValve\); did you mean ps\?"),
    ("binding a missing component", lambda b: b.system_parameter("ps", 16e6, "Pa", binds=["valv.ps"]),
     r"unknown component 'valv'"),
    ("system value out of range", lambda b: b.system_parameter("ps", -1.0, "Pa", binds=["valve.ps", "cyl.ps"]),
     r"system parameter ps \(binding valve.ps \(ServoValve\)\) = -1.0 is outside its range \(0, inf\) Pa"),
    ("bound twice", lambda b: b.system_parameter("ps", 1e7, binds=["valve.ps"]).system_parameter("p", 1e7, binds=["valve.ps"]),
     r"valve.ps \(ServoValve\) is bound twice: to 'ps' and to 'p'"),
    ("bound and own value", lambda b: b.component("v2", "ServoValve", {"ps": 1e7}).system_parameter("ps", 1e7, binds=["v2.ps"]),
     r"v2.ps \(ServoValve\) has its own value 10000000.0 and is bound to the system parameter 'ps'"),
    ("bond connector missing", lambda b: b.power_bond("line A", a=("valve", "pA_prt", "qA"), b=("cyl", "pA", "qA_line")),
     r"unknown connector 'pA_prt' of component 'valve' \(ServoValve\) in power bond 'line A'; did you mean pA_port or pB_port\?"),
    ("bond element missing", lambda b: b.power_bond("rod", a=("cyl", "F_piston", "v_piston"), b=("legs", "F_hip", "v_hip")),
     r"unknown component 'legs'"),
    ("bond line not a parameter", lambda b: b.power_bond("l", a=("valve", "pA_port", "qA"), b=("cyl", "pA", "qA_line"),
                                                         line="tlmm", impedance="Zc_A"), r"unknown parameter 'tlmm'"),
    ("bond not connected", lambda b: b.power_bond("rod", a=("cyl", "F_piston", "v_piston"), b=("leg", "F_hip", "v_hip")).files(),
     r"power bond 'rod': cyl.F_piston is not connected to 'leg'"),
    ("unknown master", lambda b: b.default_experiment(1.0, 1e-3, master="gauss-sidel"),
     r"unknown master 'gauss-sidel' \(default experiment\); did you mean gauss-seidel\?"),
    ("unknown option", lambda b: b.default_experiment(1.0, 1e-3, options={"rtoll": 1e-3}), r"unknown option 'rtoll'"),
    ("stop before start", lambda b: b.default_experiment(0.0, 1e-3), r"needs stop > start and step > 0"),
    ("multiplier", lambda b: b.component("x", "PID", multiplier=0), r"multiplier must be an integer >= 1"),
    ("connectors not exposed", lambda b: b.component("x", "PID", connectors=["u"]).connect("ref.y", "x.q_ref"),
     r"x.q_ref \(PID\) is not among the connectors given for 'x' \(u\); add it there"),
]


@pytest.mark.parametrize("what, call, message", REFUSED, ids=[r[0] for r in REFUSED])
def test_what_the_builder_refuses_it_refuses_before_writing(tmp_path, what, call, message):
    b = _joint()
    with pytest.raises(SSPError, match=message):
        call(b)
        b.write_source(tmp_path / "out")
    assert not (tmp_path / "out").exists()
    assert issubclass(SSPError, ValueError)


def test_an_empty_system_is_refused(tmp_path):
    with pytest.raises(SSPError, match="has no component"):
        SystemBuilder("empty").write_ssp(tmp_path / "e.ssp")
    assert not (tmp_path / "e.ssp").exists()


def test_the_doc_lists_the_builders_refusals():
    text = DOC.read_text()
    for example in ("unknown model 'ServoValv'", "unknown parameter 'Kpp'", "is outside its range (0, 1] m",
                    "is connected twice", "unknown connector 'pA_prt'", "unknown master 'gauss-sidel'"):
        assert example in text, example
    assert math.isfinite(float(re.search(r"largest NRMSE ([0-9.e+-]+) %", text).group(1)))
