"""Every path hydroleg reads or writes, in one module (the bottom layer: imports nothing of ours).

Sources (read-only, shipped inside the package):
  ROOT           the package root: the repository in a checkout, site-packages/hydroleg when installed
  COMPONENTS     components/<name>/ (C cores, parameter tables, READMEs, design scripts)
  SYSTEMS        ssp/systems/<name>/ (SSD + SSV sources of every system)
  PARAMETER_SETS ssp/parameter_sets/ (shared .ssv sets)

Build output (written, never inside site-packages):
  BUILD          $HYDROLEG_BUILD if set; else <repo>/build in a source checkout (a folder with
                 pyproject.toml next to components/); else the per-user cache folder
                 ${XDG_CACHE_HOME:-~/.cache}/hydroleg/<version>
  FMU_DIR        BUILD/fmus/<Model>.fmu      (pythonfmu FMUs)
  SSP_DIR        BUILD/ssp/<system>.ssp
  NATIVE_DIR     BUILD/native/{fmi2,fmi3,ssp,ssp-fmi3}
  CORES_DIR      BUILD/cores/<Model>/        (cores compiled for references, benches, tests)
  KERNEL_DIR     BUILD/kernel/               (the master's C hot loop)
  BINDING_DIR    BUILD/binding/              (the FMI binding's C logger, ssp/binding/hl_logger.c)
"""
from __future__ import annotations

import os
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
COMPONENTS = ROOT / "components"
COMMON = COMPONENTS / "common"
SYSTEMS = ROOT / "ssp" / "systems"
PARAMETER_SETS = ROOT / "ssp" / "parameter_sets"


def version() -> str:
    try:
        return metadata.version("hydroleg")
    except metadata.PackageNotFoundError:
        return "0+unknown"


def source_checkout() -> bool:
    """True when running from the repository (editable install or plain checkout)."""
    return (ROOT / "pyproject.toml").is_file() and (ROOT / "Makefile").is_file()


def user_cache() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hydroleg" / version()


def build_root() -> Path:
    env = os.environ.get("HYDROLEG_BUILD")
    if env:
        return Path(env).expanduser().resolve()
    return ROOT / "build" if source_checkout() else user_cache()


BUILD = build_root()
FMU_DIR = BUILD / "fmus"
SSP_DIR = BUILD / "ssp"
NATIVE_DIR = BUILD / "native"
CORES_DIR = BUILD / "cores"
KERNEL_DIR = BUILD / "kernel"
BINDING_DIR = BUILD / "binding"
