"""hydroleg as a Python user gets it: a wheel built with `python -m build`, installed into a fresh
virtual environment outside the repository, run from a temporary folder."""
import json
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from hydroleg.fmus import paths

from helpers import ROOT
LOCK = ROOT / "constraints.txt"
EXPERIMENT = "hdu-step"


def _shipped_dirs() -> set[str]:
    """Every folder of the three mapped trees that holds a file the package needs."""
    keep = {".py", ".c", ".h", ".toml", ".ssv", ".ssd", ".json", ".md"}
    found = set()
    for top, name in (("fmus", "hydroleg.fmus"), ("ssp", "hydroleg.ssp"), ("components", "hydroleg.components")):
        for f in (ROOT / top).rglob("*"):
            if f.is_file() and f.suffix in keep and "__pycache__" not in f.parts:
                rel = f.parent.relative_to(ROOT / top).parts
                if not any("-" in p for p in rel):          # hdu-step/ etc.: data of hydroleg.ssp.systems
                    found.add("hydroleg" if (top, *rel) == ("ssp", "public") else ".".join((name, *rel)))
    return found


def test_pyproject_lists_every_folder_that_ships_files():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    missing = _shipped_dirs() - set(cfg["packages"])
    assert not missing, f"add to [tool.setuptools] packages in pyproject.toml: {sorted(missing)}"


def test_the_lock_pins_every_dependency_exactly():
    pins = {}
    for line in LOCK.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, version = line.partition("==")
            assert version, f"{LOCK.name}: {line!r} is not an exact pin"
            pins[name.lower().replace("_", "-")] = version
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = deps["dependencies"] + deps["optional-dependencies"]["test"]
    for spec in wanted:
        name = spec.split(">")[0].split("=")[0].split("<")[0].strip().lower()
        assert name in pins, f"{name} (pyproject.toml) is not in {LOCK.name}"
    assert {"pip", "setuptools"} <= set(pins)


def _clean_env(tmp: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("HYDROLEG_", "PYTHON", "VIRTUAL_ENV"))}
    env.update(XDG_CACHE_HOME=str(tmp / "cache"), PIP_CONSTRAINT=str(LOCK), PIP_BUILD_CONSTRAINT=str(LOCK),
               PIP_DISABLE_PIP_VERSION_CHECK="1")
    return env


def _run(cmd, cwd, env, timeout=900):
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"{' '.join(map(str, cmd))} -> {p.returncode}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p


def _files(folder: Path) -> set[str]:
    return {str(f.relative_to(folder)) for f in folder.rglob("*") if f.is_file() and "__pycache__" not in f.parts}


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    env = _clean_env(tmp)
    dist = tmp / "dist"
    _run([sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(ROOT)], cwd=tmp, env=env)
    wheel = next(dist.glob("hydroleg-*.whl"))
    venv = tmp / "venv"
    _run([shutil.which("python3") or sys.executable, "-m", "venv", str(venv)], cwd=tmp, env=env)
    _run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", str(wheel)], cwd=tmp, env=env)
    return tmp, env, wheel, venv


def test_the_wheel_holds_one_import_name_and_everything_the_build_needs(wheel_venv):
    tmp, env, wheel, venv = wheel_venv
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"hydroleg", wheel.name.split("-py3")[0] + ".dist-info"}
    for need in ("hydroleg/fmus/shim/fmi2_shim.c", "hydroleg/ssp/kernel/hl_master.c", "hydroleg/ssp/kernel/hl_master.h",
                 "hydroleg/ssp/binding/hl_logger.c",
                 "hydroleg/components/common/hl_core.h", "hydroleg/components/servo_valve/ServoValve.toml",
                 "hydroleg/ssp/tools/design_lqr.py", "hydroleg/ssp/tools/identify_imc.py",
                 "hydroleg/ssp/references/leg_system.py", "hydroleg/ssp/systems/hdu-step/SystemStructure.ssd",
                 "hydroleg/ssp/parameter_sets/servo_valve_proportional.ssv",
                 "hydroleg/ssp/report/papers.toml", "hydroleg/ssp/report/templates/index.html.j2",
                 "hydroleg/ssp/report/templates/style.css"):
        assert need in names, need
    site = next((venv / "lib").glob("python3*/site-packages"))
    assert not (site / "ssp").exists() and not (site / "fmus").exists() and not (site / "components").exists()
    py = str(venv / "bin" / "python")
    for top in ("ssp", "fmus", "components"):
        p = subprocess.run([py, "-c", f"import {top}"], cwd=tmp, env=env, capture_output=True, text=True)
        assert p.returncode != 0 and "ModuleNotFoundError" in p.stderr, top


def test_an_installed_hydroleg_runs_from_any_folder_with_the_repo_metrics(wheel_venv, tmp_path):
    tmp, env, wheel, venv = wheel_venv
    site = next((venv / "lib").glob("python3*/site-packages"))
    before = _files(site / "hydroleg")
    work = tmp_path / "elsewhere"
    work.mkdir()
    exe = str(venv / "bin" / "hydroleg")
    listed = _run([exe, "list"], cwd=work, env=env).stdout
    assert EXPERIMENT in listed
    _run([exe, "run", EXPERIMENT, "--out", str(work / "out")], cwd=work, env=env)
    assert EXPERIMENT in (work / "out" / "index.html").read_text()     # the templates ship too
    sim = _run([exe, "simulate", "hdu-step", "--stop", "0.05", "--step", "1e-3", "--out", str(work / "r.csv")],
               cwd=work, env=env)
    assert "simulated" in sim.stdout and (work / "r.csv").stat().st_size > 0
    built = Path(env["XDG_CACHE_HOME"]) / "hydroleg"
    assert any(built.glob("*/fmus/ServoValve.fmu")) and any(built.glob("*/ssp/hdu-step.ssp"))
    assert _files(site / "hydroleg") == before, "hydroleg wrote into site-packages"
    ours = json.loads((work / "out" / EXPERIMENT / "summary.json").read_text())
    from hydroleg.ssp.experiments import REGISTRY, RunContext
    repo = REGISTRY[EXPERIMENT](RunContext(tmp_path / "repo"))
    theirs = json.loads(repo.write(tmp_path / "repo").read_text())
    # the same sources, compiler, flags and locked libraries: the same numbers, bit for bit
    assert ours["metrics"] == theirs["metrics"]
    assert (ours["master"], ours["step_s"]) == (theirs["master"], theirs["step_s"])


def test_build_output_goes_where_the_docs_say(monkeypatch, tmp_path):
    assert paths.source_checkout() and paths.BUILD == (ROOT / "build") or os.environ.get("HYDROLEG_BUILD")
    monkeypatch.setenv("HYDROLEG_BUILD", str(tmp_path / "b"))
    assert paths.build_root() == tmp_path / "b"
    monkeypatch.delenv("HYDROLEG_BUILD")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "c"))
    assert paths.user_cache() == tmp_path / "c" / "hydroleg" / paths.version()
