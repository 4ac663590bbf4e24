"""Tests for the SSP orchestration layer (archive, reader, master, recorder)."""

from __future__ import annotations

import math
import stat
import tempfile
import textwrap
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from hydroleg.ssp.archive import ArchiveError, extract_archive, open_ssp
from hydroleg.ssp.master import CosimError, Simulation, simulate_ssp
from hydroleg.ssp.reader import SSPError, read_ssd

# --------------------------------------------------------------------------- FMUs

INTEGRATOR = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class SspTestIntegrator(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.k = 1.0
        self.y0 = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("y0", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self.y = self.y0

    def do_step(self, current_time, step_size):
        self.y = self.y + self.k * self.u * step_size
        return True
'''

GAIN = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class SspTestGain(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.y = 0.0
        self.g = 1.0
        self.register_variable(Real("x", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("g", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        self.y = self.g * self.x
        return True
'''

FAILING = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status


class SspTestFailing(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.y = 0.0
        self.fail_at = 1e9
        self.register_variable(Real("x", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_at:
            self.log(f"SspTestFailing: refusing step at t={current_time}", Fmi2Status.error)
            return False
        self.y = self.x
        return True
'''

COUNTER = '''
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class SspTestCounter(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m = 0
        self.b = False
        self.n = 0
        self.odd = False
        self.r = 0.0
        self.step = 1
        self.register_variable(Integer("m", causality=Fmi2Causality.input))
        self.register_variable(Boolean("b", causality=Fmi2Causality.input))
        self.register_variable(Integer("n", causality=Fmi2Causality.output))
        self.register_variable(Boolean("odd", causality=Fmi2Causality.output))
        self.register_variable(Real("r", causality=Fmi2Causality.output))
        self.register_variable(Integer("step", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        self.n = self.n + self.step
        self.odd = self.n % 2 == 1
        self.r = float(self.m) + (0.5 if self.b else 0.0)
        return True
'''


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    from pythonfmu.builder import FmuBuilder

    d = tmp_path_factory.mktemp("fmus")
    out = {}
    for key, script_name, text in (("integrator", "ssp_test_integrator.py", INTEGRATOR),
                                   ("gain", "ssp_test_gain.py", GAIN),
                                   ("failing", "ssp_test_failing.py", FAILING),
                                   ("counter", "ssp_test_counter.py", COUNTER)):
        src = d / "src" / key
        src.mkdir(parents=True)
        script = src / script_name
        script.write_text(textwrap.dedent(text))
        out[key] = Path(FmuBuilder.build_FMU(script, dest=d, canGetAndSetFMUstate=True))
        assert out[key].is_file()
    return out


# --------------------------------------------------------------------- SSD helpers

HEADER = ('<?xml version="1.0" encoding="UTF-8"?>\n'
          '<ssd:SystemStructureDescription version="1.0" name="{name}"\n'
          '  xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"\n'
          '  xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"\n'
          '  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">\n')


def component(name, source, connectors, bindings=""):
    conns = "".join(f'<ssd:Connector name="{n}" kind="{k}"><ssc:{t}/></ssd:Connector>'
                    for n, k, t in connectors)
    return (f'<ssd:Component name="{name}" source="{source}" type="application/x-fmu-sharedlibrary">'
            f'<ssd:Connectors>{conns}</ssd:Connectors>{bindings}</ssd:Component>\n')


def inline_binding(params, prefix=None):
    p = "".join(f'<ssv:Parameter name="{n}"><ssv:Real value="{v!r}"/></ssv:Parameter>'
                for n, v in params.items())
    pre = f' prefix="{prefix}"' if prefix else ""
    return (f'<ssd:ParameterBindings><ssd:ParameterBinding{pre}><ssd:ParameterValues>'
            f'<ssv:ParameterSet version="1.0" name="inline"><ssv:Parameters>{p}</ssv:Parameters>'
            f'</ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>')


def ssv_file(params):
    p = "".join(f'<ssv:Parameter name="{n}"><ssv:Real value="{v!r}"/></ssv:Parameter>'
                for n, v in params.items())
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<ssv:ParameterSet version="1.0" name="ext" '
            'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">'
            f'<ssv:Parameters>{p}</ssv:Parameters></ssv:ParameterSet>\n')


DELAY_LINE = ('<ssd:Annotations><ssc:Annotation type="org.hydroleg.delay-line"/></ssd:Annotations>'
              '</ssd:Connection>')


def ssd(components, connections, name="loop", experiment=""):
    """connections: (start element, start connector, end element, end connector[, "delay-line"])"""
    conns = "".join(f'<ssd:Connection startElement="{a}" startConnector="{b}" '
                    f'endElement="{c}" endConnector="{d}"' + (">" + DELAY_LINE if rest == ["delay-line"] else "/>")
                    for a, b, c, d, *rest in map(tuple, connections))
    return (HEADER.format(name=name) + f'<ssd:System name="{name}"><ssd:Elements>\n'
            + "".join(components) + f'</ssd:Elements><ssd:Connections>{conns}</ssd:Connections>'
            '</ssd:System>' + experiment + '</ssd:SystemStructureDescription>\n')


def write_ssp(path, ssd_text, files):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        if ssd_text is not None:
            zf.writestr("SystemStructure.ssd", ssd_text)
        for arcname, data in files.items():
            if isinstance(data, Path):
                zf.write(data, arcname)
            else:
                zf.writestr(arcname, data)
    return path


G, K, Y0 = 0.5, 2.0, 1.0
H = 0.1


def loop_ssd(k_file="resources/integ.ssv", extra_comp=""):
    gain = component("gain", "resources/gain.fmu",
                     [("x", "input", "Real"), ("y", "output", "Real"), ("g", "parameter", "Real")],
                     inline_binding({"g": G}))
    integ = component(
        "integ", "resources/integrator.fmu",
        [("u", "input", "Real"), ("y", "output", "Real")],
        '<ssd:ParameterBindings>'
        f'<ssd:ParameterBinding source="{k_file}"/>'
        + inline_binding({"integ.y0": Y0}, prefix="integ.")[len('<ssd:ParameterBindings>'):])
    return ssd([gain, integ],
               [("gain", "y", "integ", "u"), ("integ", "y", "gain", "x")],
               experiment='<ssd:DefaultExperiment startTime="0" stopTime="1"/>')


@pytest.fixture
def loop_ssp(tmp_path, fmus):
    def make(k=K, name="loop.ssp"):
        return write_ssp(tmp_path / name, loop_ssd(), {
            "resources/gain.fmu": fmus["gain"],
            "resources/integrator.fmu": fmus["integrator"],
            "resources/integ.ssv": ssv_file({"k": k}),
        })
    return make


def expected(master, n, k=K, g=G, y0=Y0, h=H):
    """Closed-form discrete recursion of the gain/integrator loop (same float ops as the FMUs)."""
    I, Gy = [y0], [0.0]  # integrator output, gain output at communication points
    U, X = [0.0], [y0]  # inputs as set into the FMUs
    for _ in range(n):
        if master == "jacobi":
            x, u = I[-1], Gy[-1]
            gy = g * x
            iy = I[-1] + k * u * h
        else:  # gauss-seidel, order gain -> integ
            x = I[-1]
            gy = g * x
            u = gy
            iy = I[-1] + k * u * h
        I.append(iy), Gy.append(gy), U.append(u), X.append(x)
    return {"gain.x": X, "gain.y": Gy, "integ.u": U, "integ.y": I}


# ------------------------------------------------------------------------- tests

@pytest.mark.parametrize("master", ["jacobi", "gauss-seidel"])
def test_bindings_and_exact_recursion(loop_ssp, master):
    n = 10
    res = simulate_ssp(loop_ssp(), stop_time=n * H, step_size=H, master=master)
    assert res.columns == ["gain.x", "gain.y", "integ.u", "integ.y"]
    assert res.data.shape == (n + 1, 4)
    np.testing.assert_array_equal(res.time, [k * H for k in range(n + 1)])
    exp = expected(master, n)
    for col, values in exp.items():
        assert res[col].tolist() == values, col

    # changing k in the external .ssv changes the result predictably
    res3 = simulate_ssp(loop_ssp(k=3.0, name="k3.ssp"), stop_time=n * H, step_size=H, master=master)
    assert res3["integ.y"].tolist() == expected(master, n, k=3.0)["integ.y"]
    assert res3["integ.y"][-1] != res["integ.y"][-1]

    # parameter overrides win over SSD bindings
    res4 = simulate_ssp(loop_ssp(), stop_time=n * H, step_size=H, master=master,
                        parameters={"integ.k": 4.0, "gain.g": 0.25})
    assert res4["integ.y"].tolist() == expected(master, n, k=4.0, g=0.25)["integ.y"]


def test_jacobi_and_gauss_seidel_differ_by_one_step_delay(loop_ssp):
    n = 5
    with open_ssp(loop_ssp()) as folder:
        system = read_ssd(folder)
        assert system.default_experiment == {"startTime": 0.0, "stopTime": 1.0}
        assert system.component("integ").parameter_values == {"k": K, "y0": Y0}
        assert system.component("gain").parameter_values == {"g": G}
        sim = Simulation(system)
        assert sim.order == ["gain", "integ"]  # cycle broken by SSD order
        rj = sim.run(n * H, H, master="jacobi")
        rg = sim.run(n * H, H, master="gauss-seidel")
        assert sim.order == ["gain", "integ"]
        # Jacobi: integ sees the gain output of the previous point; GS: of the current one
        assert rj["integ.u"][2:].tolist() == rj["gain.y"][1:-1].tolist()
        assert rg["integ.u"][1:].tolist() == rg["gain.y"][1:].tolist()
        rr = sim.run(n * H, H, master="gauss-seidel", order=["integ", "gain"])
        assert sim.order == ["integ", "gain"]
        assert rr["integ.y"].tolist() != rg["integ.y"].tolist()
        with pytest.raises(ValueError):
            sim.run(n * H, H, master="gauss-seidel", order=["integ"])


def test_csv_header_and_values(loop_ssp, tmp_path):
    out = tmp_path / "out.csv"
    res = simulate_ssp(loop_ssp(), stop_time=0.5, step_size=H, out_csv=out)
    lines = out.read_text().splitlines()
    assert lines[0] == "time,gain.x,gain.y,integ.u,integ.y"
    assert len(lines) == 6 + 1
    rows = [[float(v) for v in line.split(",")] for line in lines[1:]]
    table = np.column_stack([res.time, res.data])
    assert np.array_equal(np.array(rows), table)  # repr-exact round trip
    assert lines[1].split(",")[0] == "0.0"
    # deterministic
    res.to_csv(tmp_path / "again.csv")
    assert (tmp_path / "again.csv").read_text() == out.read_text()
    assert res.wall_time_s > 0


def test_unknown_override_is_refused(loop_ssp):
    with pytest.raises(SSPError, match="integ.*nope"):
        simulate_ssp(loop_ssp(), stop_time=0.2, step_size=H, parameters={"integ.nope": 1.0})


# ------------------------------------------------------------- archive safety

def _fresh_dest(tmp_path):
    base = tmp_path / "a" / "b"
    base.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(dir=base))


def test_zip_slip_refused(tmp_path):
    bad = tmp_path / "slip.ssp"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("SystemStructure.ssd", "<x/>")
        zf.writestr("../../../escape_slip.txt", "pwned")
    dest = _fresh_dest(tmp_path)
    with pytest.raises(ArchiveError, match="escape_slip"):
        extract_archive(bad, dest)
    assert not (dest / "../../../escape_slip.txt").resolve().exists()
    assert not (tmp_path / "escape_slip.txt").exists()
    assert list(dest.iterdir()) == []  # checked before anything was written


ABS_ESCAPE = str(Path(tempfile.gettempdir()) / "sspwork_abs_escape.txt")


@pytest.mark.parametrize("name", [ABS_ESCAPE, "a\\..\\..\\esc.txt", "ok/../../esc2.txt"])
def test_bad_entry_names_refused(tmp_path, name):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr(zipfile.ZipInfo(name), "x")
    dest = _fresh_dest(tmp_path)
    with pytest.raises(ArchiveError):
        extract_archive(bad, dest)
    assert list(dest.iterdir()) == []
    assert not Path(ABS_ESCAPE).exists()


def test_symlink_entry_refused(tmp_path):
    bad = tmp_path / "link.ssp"
    info = zipfile.ZipInfo("resources/link")
    info.create_system = 3
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("SystemStructure.ssd", "<x/>")
        zf.writestr(info, "/etc/passwd")
    dest = _fresh_dest(tmp_path)
    with pytest.raises(ArchiveError, match="resources/link"):
        extract_archive(bad, dest)
    assert list(dest.iterdir()) == []
    with pytest.raises(ArchiveError):
        with open_ssp(bad):
            pass


def test_zip_bomb_and_duplicates_refused(tmp_path):
    bomb = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("zeros.bin", b"\0" * (8 << 20))
    with pytest.raises(ArchiveError, match="ratio"):
        extract_archive(bomb, _fresh_dest(tmp_path))
    dup = tmp_path / "dup.ssp"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with zipfile.ZipFile(dup, "w") as zf:
            zf.writestr("a.txt", "1")
            zf.writestr("a.txt", "2")
    with pytest.raises(ArchiveError, match="duplicate"):
        extract_archive(dup, _fresh_dest(tmp_path))
    nonempty = _fresh_dest(tmp_path)
    (nonempty / "x").write_text("x")
    with pytest.raises(ArchiveError):
        extract_archive(dup, nonempty)


def test_doctype_refused(tmp_path, fmus):
    text = loop_ssd().replace(
        '<?xml version="1.0" encoding="UTF-8"?>\n',
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<!DOCTYPE foo [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>\n')
    p = write_ssp(tmp_path / "dt.ssp", text, {"resources/gain.fmu": fmus["gain"],
                                              "resources/integrator.fmu": fmus["integrator"],
                                              "resources/integ.ssv": ssv_file({"k": K})})
    with pytest.raises(ArchiveError, match="DOCTYPE"):
        simulate_ssp(p, 0.1, H)


def test_missing_ssd_refused(tmp_path, fmus):
    p = write_ssp(tmp_path / "nossd.ssp", None, {"resources/gain.fmu": fmus["gain"]})
    with pytest.raises(SSPError, match="SystemStructure.ssd"):
        simulate_ssp(p, 0.1, H)


def _bad_system(tmp_path, fmus, components, connections, name="bad.ssp"):
    p = write_ssp(tmp_path / name, ssd(components, connections),
                  {"resources/gain.fmu": fmus["gain"], "resources/integrator.fmu": fmus["integrator"]})
    with open_ssp(p) as folder:
        read_ssd(folder)


GAIN_CONNS = [("x", "input", "Real"), ("y", "output", "Real")]


def test_unknown_connector_refused(tmp_path, fmus):
    with pytest.raises(SSPError, match="nope"):
        _bad_system(tmp_path, fmus,
                    [component("a", "resources/gain.fmu", GAIN_CONNS),
                     component("b", "resources/gain.fmu", GAIN_CONNS)],
                    [("a", "nope", "b", "x")])
    with pytest.raises(SSPError, match="unknown end element"):
        _bad_system(tmp_path, fmus, [component("a", "resources/gain.fmu", GAIN_CONNS)],
                    [("a", "y", "zzz", "x")], name="bad2.ssp")


def test_type_mismatch_refused(tmp_path, fmus):
    with pytest.raises(SSPError, match="type mismatch"):
        _bad_system(tmp_path, fmus,
                    [component("a", "resources/gain.fmu", GAIN_CONNS),
                     component("b", "resources/gain.fmu", [("x", "input", "Integer"),
                                                           ("y", "output", "Real")])],
                    [("a", "y", "b", "x")])


def test_duplicate_components_and_bad_wiring_refused(tmp_path, fmus):
    with pytest.raises(SSPError, match="duplicate component"):
        _bad_system(tmp_path, fmus,
                    [component("a", "resources/gain.fmu", GAIN_CONNS),
                     component("a", "resources/gain.fmu", GAIN_CONNS)], [])
    with pytest.raises(SSPError, match="connected twice"):
        _bad_system(tmp_path, fmus,
                    [component("a", "resources/gain.fmu", GAIN_CONNS),
                     component("b", "resources/gain.fmu", GAIN_CONNS)],
                    [("a", "y", "b", "x"), ("b", "y", "b", "x")], name="b2.ssp")
    with pytest.raises(SSPError, match="expected input"):
        _bad_system(tmp_path, fmus,
                    [component("a", "resources/gain.fmu", GAIN_CONNS),
                     component("b", "resources/gain.fmu", GAIN_CONNS)],
                    [("a", "y", "b", "y")], name="b3.ssp")
    with pytest.raises(SSPError, match="not found"):
        _bad_system(tmp_path, fmus, [component("a", "resources/missing.fmu", GAIN_CONNS)], [],
                    name="b4.ssp")


# ----------------------------------------------------------------- FMU failure

def test_discard_stops_run_with_partial_result(tmp_path, fmus):
    comps = [component("gain", "resources/gain.fmu", GAIN_CONNS, inline_binding({"g": 2.0})),
             component("failer", "resources/failing.fmu", GAIN_CONNS,
                       inline_binding({"fail_at": 0.25}))]
    p = write_ssp(tmp_path / "fail.ssp", ssd(comps, [("gain", "y", "failer", "x"),
                                                    ("failer", "y", "gain", "x")]),
                  {"resources/gain.fmu": fmus["gain"], "resources/failing.fmu": fmus["failing"]})
    messages = []
    for master in ("jacobi", "gauss-seidel"):
        with pytest.raises(CosimError) as ei:
            simulate_ssp(p, stop_time=1.0, step_size=H, master=master,
                         logger=lambda *a: messages.append(a))
        err = ei.value
        msg = str(err)
        assert "failer" in msg and "fmi2DoStep" in msg and "fmi2Discard" in msg
        assert "t=0.3" in msg
        assert "SspTestFailing: refusing step" in msg  # the FMU's own log message
        assert any(m[0] == "failer" and "refusing step" in m[3] for m in messages)
        assert math.isclose(err.time, 0.3)
        assert err.result is not None
        assert len(err.result.time) == 4  # t0 + the three completed steps
        np.testing.assert_allclose(err.result.time, [0.0, 0.1, 0.2, 0.3])
        assert not np.isnan(err.result.data).any()
        assert err.result.columns == ["gain.x", "gain.y", "failer.x", "failer.y"]


def test_nonfinite_output_stops_run(loop_ssp):
    with pytest.raises(CosimError, match=r"gain\.y.*nan.*t=0\.1") as ei:
        simulate_ssp(loop_ssp(), stop_time=0.5, step_size=H, parameters={"gain.g": float("nan")})
    assert len(ei.value.result.time) == 1


def test_integer_and_boolean_connections(tmp_path, fmus):
    conns = [("m", "input", "Integer"), ("b", "input", "Boolean"), ("n", "output", "Integer"),
             ("odd", "output", "Boolean"), ("r", "output", "Real")]
    int_binding = ('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
                   '<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>'
                   '<ssv:Parameter name="step"><ssv:Integer value="3"/></ssv:Parameter>'
                   '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
                   '</ssd:ParameterBinding></ssd:ParameterBindings>')
    comps = [component("c1", "resources/counter.fmu", conns, int_binding),
             component("c2", "resources/counter.fmu", conns)]
    p = write_ssp(tmp_path / "int.ssp", ssd(comps, [("c1", "n", "c2", "m"), ("c1", "odd", "c2", "b")]),
                  {"resources/counter.fmu": fmus["counter"]})
    res = simulate_ssp(p, stop_time=0.3, step_size=H, master="gauss-seidel")
    assert res["c1.n"].tolist() == [0, 3, 6, 9]
    assert res["c1.odd"].tolist() == [0, 1, 0, 1]
    assert res["c2.m"].tolist() == [0, 3, 6, 9]
    assert res["c2.r"].tolist() == [0.0, 3.5, 6.0, 9.5]
    assert res["c2.n"].tolist() == [0, 1, 2, 3]
    rj = simulate_ssp(p, stop_time=0.3, step_size=H, master="jacobi")
    assert rj["c2.r"].tolist() == [0.0, 0.0, 3.5, 6.0]


@pytest.mark.parametrize("master", ["jacobi", "gauss-seidel", "multirate", "iterative", "adaptive"])
def test_integer_and_boolean_values_in_c_equal_the_python_oracle(tmp_path, fmus, monkeypatch, master):
    """Integer and Boolean connections in a loop (c1.n -> c2.m, c2.odd -> c1.b) move one value
    at a time in the C kernel (hl_master.c set_inputs / get_outputs), the iterative master
    iterating them plainly: the rows and statistics of the Python oracle, bit for bit."""
    from oracle import python_masters
    conns = [("m", "input", "Integer"), ("b", "input", "Boolean"), ("n", "output", "Integer"),
             ("odd", "output", "Boolean"), ("r", "output", "Real")]
    comps = [component("c1", "resources/counter.fmu", conns), component("c2", "resources/counter.fmu", conns)]
    p = write_ssp(tmp_path / "int_loop.ssp", ssd(comps, [("c1", "n", "c2", "m"), ("c2", "odd", "c1", "b")]),
                  {"resources/counter.fmu": fmus["counter"]})
    c = simulate_ssp(p, stop_time=0.5, step_size=H, master=master)
    python_masters(monkeypatch)
    py = simulate_ssp(p, stop_time=0.5, step_size=H, master=master)
    assert c.columns == py.columns and np.array_equal(c.data, py.data) and c.stats == py.stats
    assert c["c2.m"][1:].tolist() != [0] * 5 and set(c["c1.b"].tolist()) == {0.0, 1.0}


def test_iterative_master_finds_the_implicit_fixed_point(loop_ssp):
    """Each step iterated with rollback until inputs = outputs at t + h: the loop
    integ.y' = k g integ.y then follows implicit Euler, y_n = y0 / (1 - k g h)^n."""
    n = 20
    with open_ssp(loop_ssp()) as folder:
        sim = Simulation(read_ssd(folder))
        r = sim.run(n * H, H, master="iterative", rtol=1e-12, atol=1e-14)
        jac = Simulation(read_ssd(folder)).run(n * H, H, master="jacobi")
    y = r["integ.y"]
    exact = Y0 / (1.0 - K * G * H) ** np.arange(n + 1)
    assert np.max(np.abs(y - exact) / np.abs(exact)) < 1e-9
    assert np.max(np.abs(jac["integ.y"] - exact) / np.abs(exact)) > 1e-4   # Jacobi is explicit


def test_iterative_master_reports_no_fixed_point(loop_ssp):
    """k g h = 1: the step's equations y = y_n + k h g y have no solution whatever the
    accelerator does: stopped after max_iterations, the signal named, rows kept."""
    with open_ssp(loop_ssp(k=1.0 / (G * H), name="singular.ssp")) as folder:
        with pytest.raises(CosimError, match=r"no fixed point after 8 iterations at t=0\.0 .*(gain|integ)\.y") as e:
            Simulation(read_ssd(folder)).run(5 * H, H, master="iterative", max_iterations=8)
    assert e.value.result is not None and len(e.value.result.time) >= 1


def test_iterative_master_converges_where_plain_iteration_diverges(loop_ssp):
    """k g h = 500: plain fixed-point iteration multiplies the error by k g h = 500 per
    iteration; IQN-ILS solves the (linear) step in a few iterations, to implicit Euler."""
    n, k = 5, 1e4
    with open_ssp(loop_ssp(k=k, name="stiff.ssp")) as folder:
        sim = Simulation(read_ssd(folder))
        r = sim.run(n * H, H, master="iterative", rtol=1e-12, atol=1e-30)   # y falls to 3e-14
        # too few iterations for the accelerator: the same clear error
        with pytest.raises(CosimError, match=r"no fixed point after 2 iterations at t=0\.0"):
            sim.run(n * H, H, master="iterative", max_iterations=2)
    exact = Y0 / (1.0 - k * G * H) ** np.arange(n + 1)
    assert np.max(np.abs(r["integ.y"] - exact) / np.abs(exact)) < 1e-9
    assert r.stats["max_iterations_used"] <= 6, r.stats
