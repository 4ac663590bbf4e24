"""Pack the SSP sources under ssp/systems/<name>/ into build/ssp/<name>.ssp.

Archive layout (SSP 1.0): SystemStructure.ssd at the root; every FMU the SSD
references (source="resources/<Model>.fmu") and every parameter set
(<component>.ssv) under resources/.  Every parameter set is named "default".
"""
from __future__ import annotations

import re
import zipfile
from pathlib import Path

from hydroleg.fmus.paths import FMU_DIR, SSP_DIR, SYSTEMS as SOURCES

_SOURCE = re.compile(r'source="resources/([^"]+)"')


def names() -> list[str]:
    return sorted(p.name for p in SOURCES.iterdir() if (p / "SystemStructure.ssd").exists())


def ssp_path(name: str) -> Path:
    return SSP_DIR / f"{name}.ssp"


def pack(name: str, fmu_dir: Path = FMU_DIR, out_dir: Path = SSP_DIR) -> Path:
    src = SOURCES / name
    ssd = (src / "SystemStructure.ssd").read_text()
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
            else:
                z.write(src / res, f"resources/{res}")
    tmp.replace(target)
    return target


def pack_all() -> list[Path]:
    return [pack(n) for n in names()]


def build_everything(quiet: bool = False) -> None:
    """Every FMU, then every SSP archive (`hydroleg build`, `make build`)."""
    from hydroleg.fmus import build
    for p in build.build_all():
        if not quiet:
            print(f"built {p}")
    for p in pack_all():
        if not quiet:
            print(f"packed {p}")


if __name__ == "__main__":
    build_everything()
