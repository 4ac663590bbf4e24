"""Pack the SSP sources under ssp/systems/<name>/ into build/ssp/<name>.ssp.

Archive layout (SSP 1.0): SystemStructure.ssd at the root; every FMU the SSD
references (source="resources/<Model>.fmu") and every parameter set
(<component>.ssv) under resources/.  Every parameter set is named "default".
"""
from __future__ import annotations

import re
import zipfile
from pathlib import Path

from hydroleg.fmus.paths import FMU_DIR, NATIVE_DIR, SSP_DIR, SYSTEMS as SOURCES

_SOURCE = re.compile(r'source="resources/([^"]+)"')

# The builds of every FMU: pythonfmu (build/fmus, build/ssp) and native, plain C, no Python
# needed by the importer, as FMI 2.0 (build/native/fmi2, build/native/ssp) and as FMI 3.0
# (build/native/fmi3, build/native/ssp-fmi3): the same SSD and SSV.
BUILDS = ("pythonfmu", "native", "native-fmi3")
_FMU_DIRS = {"pythonfmu": FMU_DIR, "native": NATIVE_DIR / "fmi2", "native-fmi3": NATIVE_DIR / "fmi3"}
_SSP_DIRS = {"pythonfmu": SSP_DIR, "native": NATIVE_DIR / "ssp", "native-fmi3": NATIVE_DIR / "ssp-fmi3"}


def _check(build: str) -> str:
    if build not in BUILDS:
        raise ValueError(f"unknown FMU build {build!r}: expected one of {', '.join(BUILDS)}")
    return build


def names() -> list[str]:
    return sorted(p.name for p in SOURCES.iterdir() if (p / "SystemStructure.ssd").exists())


def defaults(name: str):
    """The run defaults of our system ``name`` (reader.RunDefaults: master, step, stop, options)
    from its source SSD: the one place a shipped system's defaults are written."""
    from .reader import read_ssd
    return read_ssd(SOURCES / name, source_tree=True).defaults


def fmu_dir(build: str = "pythonfmu") -> Path:
    return _FMU_DIRS[_check(build)]


def ssp_path(name: str, build: str = "pythonfmu") -> Path:
    return _SSP_DIRS[_check(build)] / f"{name}.ssp"


def _own_sets_with_system_values(src: Path) -> dict[str, str]:
    """A component's own parameter set (its first binding) with the values of the system
    parameters bound to it appended, per .ssv file: the archive then carries each value where
    an engine that applies only a component's first binding (libcosim) finds it too, equal to
    the system's (the reader refuses the two when they differ)."""
    from .reader import read_ssd
    system = read_ssd(src, source_tree=True)
    text = (src / "SystemStructure.ssd").read_text()
    out = {}
    for comp in system.components:
        if not comp.system_bound:
            continue
        own = re.search(rf'<ssd:Component name="{re.escape(comp.name)}".*?<ssd:ParameterBinding source="resources/([^"]+)"',
                        text, re.S)
        if own is None or own.group(1) == "system.ssv":
            raise ValueError(f"{src.name}: component {comp.name!r} binds system parameters but has no own .ssv first")
        extra = "".join(f'    <ssv:Parameter name="{var}"><ssv:Real value="{float(system.parameters[sp])!r}"/></ssv:Parameter>\n'
                        for var, sp in comp.system_bound.items())
        ssv = (src / own.group(1)).read_text()
        out[own.group(1)] = ssv.replace("  </ssv:Parameters>", extra + "  </ssv:Parameters>", 1)
    return out


def is_built(build: str = "pythonfmu") -> bool:
    return all(ssp_path(n, build).exists() for n in names())


def pack(name: str, fmu_dir: Path = FMU_DIR, out_dir: Path = SSP_DIR, sources: Path = SOURCES) -> Path:
    """The archive of the system ``sources/name`` (default: ours) with the FMUs of ``fmu_dir``."""
    src = sources / name
    ssd = (src / "SystemStructure.ssd").read_text()
    merged = _own_sets_with_system_values(src)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name}.ssp"
    tmp = target.with_suffix(".ssp.part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        for res in sorted(set(_SOURCE.findall(ssd))):
            if res.endswith(".fmu"):
                fmu = fmu_dir / res
                if not fmu.exists():
                    raise FileNotFoundError(f"{name}: {fmu} not built (run `make build`)")
                z.write(fmu, f"resources/{res}")
            elif res in merged:
                z.writestr(f"resources/{res}", merged[res])
            else:
                z.write(src / res, f"resources/{res}")
    tmp.replace(target)
    return target


def pack_all(build: str = "pythonfmu") -> list[Path]:
    return [pack(n, fmu_dir(build), _SSP_DIRS[build]) for n in names()]


def build_everything(quiet: bool = False) -> None:
    """Every build of every FMU, then every SSP archive of each (`hydroleg build`, `make build`).

    The native FMUs carry a binary for every platform whose cross compiler is present
    (hydroleg.fmus.native.shippable_platforms: with its emulator, so that the tests run it)."""
    from hydroleg.fmus import build, native
    say = (lambda *a: None) if quiet else print
    for p in build.build_all():
        say(f"built {p}")
    for p in pack_all("pythonfmu"):
        say(f"packed {p}")
    plats = native.shippable_platforms()
    for p in native.build_all(plats):
        say(f"built {p}")
    for p in pack_all("native") + pack_all("native-fmi3"):
        say(f"packed {p}")
    say(native.platform_report(plats))


if __name__ == "__main__":
    build_everything()
