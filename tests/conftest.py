"""Shared fixtures: the built FMUs/SSPs and the raw-FMI driver (helpers.RawFMU)."""
from __future__ import annotations

import hydroleg.fmus  # noqa: F401  before numpy: its __init__ keeps OpenBLAS single-threaded
import pytest
# Bind the installed pythonfmu before any FMU runs in this process: pythonfmu's
# wrapper puts each FMU's resources/ (which holds a copy of pythonfmu without
# its binaries) first on sys.path, and a later `import pythonfmu.builder`
# would pick that copy and build FMUs without binaries.
import pythonfmu.builder  # noqa: F401

from hydroleg.fmus import build
from hydroleg.ssp import packing

from helpers import RawFMU


@pytest.fixture(scope="session", autouse=True)
def built():
    """Build every FMU and SSP (both builds) once if `make build` has not."""
    models = [t.stem for d in build.component_dirs() for t in d.glob("*.toml")]
    if not all((build.FMU_DIR / f"{m}.fmu").exists() for m in models) or \
            not all(packing.is_built(b) for b in packing.BUILDS):
        packing.build_everything()
    return build.FMU_DIR


@pytest.fixture
def raw_fmu():
    made = []

    def make(model, params=None, **kw):
        f = RawFMU(model, params, **kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.close()
