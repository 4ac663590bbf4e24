"""The public API (docs/api.md): its python blocks run, in one namespace, in order; what the
package hydroleg exports; the CSV's JSON sidecar; the errors a script meets."""
import json
import re
from pathlib import Path

import numpy as np
import pytest

import hydroleg

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def test_the_examples_of_docs_api_run():
    blocks = BLOCK.findall(DOC.read_text())
    assert len(blocks) >= 5
    ns: dict = {}
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), ns)   # noqa: S102 -- our own documentation
    assert ns["r"].meta["master"] == "gauss-seidel"


def test_the_package_exports_its_api_and_nothing_else_is_promised():
    assert set(hydroleg.__all__) == {"CosimError", "Result", "SSPError", "SweepResult", "SystemBuilder",
                                     "master_names", "parameters", "signals", "simulate", "sweep", "systems"}
    assert all(hasattr(hydroleg, n) for n in hydroleg.__all__)
    import importlib
    for sub in ("hydroleg.components", "hydroleg.components.common", "hydroleg.fmus.paths", "hydroleg.ssp.master"):
        importlib.import_module(sub)   # the library's subpackages import as before


def test_simulate_equals_simulate_ssp_and_names_its_units(tmp_path):
    from hydroleg.ssp import packing
    from hydroleg.ssp.master import simulate_ssp
    a = hydroleg.simulate("hdu-step", stop=0.05)
    b = simulate_ssp(str(packing.ssp_path("hdu-step")), 0.05)
    assert a.columns == b.columns and np.array_equal(a.data, b.data)
    assert a.units["hdu.F_out"] == "N" and a.units["hdu.p1"] == "Pa" and a.units["hdu.x_piston"] == "m"
    by_path = hydroleg.simulate(str(packing.ssp_path("hdu-step")), stop=0.05, outputs=["hdu.F_out"])
    assert np.array_equal(by_path["hdu.F_out"], a["hdu.F_out"]) and by_path.units == {"hdu.F_out": "N"}
    a.to_csv(tmp_path / "a.csv")
    side = json.loads((tmp_path / "a.json").read_text())
    assert side["columns"] == ["time", *a.columns] and set(side["units"]) == {"time", *a.columns}
    assert (tmp_path / "a.csv").read_text().splitlines()[0] == ",".join(["time", *a.columns])


def test_a_scripts_mistakes_are_named():
    with pytest.raises(hydroleg.SSPError, match="did you mean hdu-step"):
        hydroleg.simulate("hdu-stp")
    with pytest.raises(hydroleg.SSPError, match="hdu.Fout"):
        hydroleg.simulate("hdu-step", outputs=["hdu.Fout"])
    with pytest.raises(ValueError, match="not an option"):
        hydroleg.simulate("hdu-step", master="jacobi", rtol=1e-3)
    with pytest.raises(hydroleg.CosimError, match="K0"):
        hydroleg.simulate("hdu-step", stop=0.01, params={"hdu.K0": -1.0})
    with pytest.raises(FileNotFoundError):
        hydroleg.simulate("/nonexistent/x.ssp")


def test_to_dataframe_says_how_to_get_pandas(monkeypatch):
    import builtins
    real = builtins.__import__

    def no_pandas(name, *a, **k):
        if name == "pandas":
            raise ImportError("no pandas")
        return real(name, *a, **k)
    r = hydroleg.simulate("hdu-step", stop=0.01)
    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(ImportError, match=r"pip install hydroleg\[pandas\]"):
        r.to_dataframe()
