"""Build every component into an FMI 2.0 co-simulation FMU (pythonfmu, with the C core inside).

For each folder under components/ (with a <Model>.toml and a C core):
  1. generate the C header from the table and compile the core (system cc);
  2. write <Model>.json (the table for the slave) next to it;
  3. build the FMU with pythonfmu from one generated slave module (the
     shared base slave followed by the component's class) whose name carries
     a content hash (see slave_module);
  4. post-process the archive: units, ranges and descriptions into the
     modelDescription; binaries/linux64/<Model>.so becomes the FMI shim
     (fmus/shim/fmi2_shim.c) with pythonfmu's library beside it; platforms
     whose C core was not built (win64) are not shipped.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from . import ccompile, model_description as md, paths, table as tbl

ROOT = paths.ROOT
COMPONENTS = paths.COMPONENTS
BUILD = paths.BUILD
FMU_DIR = paths.FMU_DIR
SSP_DIR = paths.SSP_DIR
HERE = Path(__file__).resolve().parent


def component_dirs() -> list[Path]:
    """Every component folder: one parameter table (<Model>.toml) and its C core (*.c)."""
    return sorted(p for p in COMPONENTS.iterdir() if p.is_dir() and len(list(p.glob("*.toml"))) == 1
                  and any(p.glob("*.c")))


def _digest(*paths: Path) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(p.read_bytes())
    return h.hexdigest()[:10]


def _fmpy_include() -> str:
    import fmpy
    return os.path.join(os.path.dirname(fmpy.__file__), "c-code")


def libpython() -> tuple[str, str]:
    """The libpython of this interpreter: (its path, "" if none is installed; its soname).
    The shim loads it into a process that has no Python (a plain C importer)."""
    import sysconfig
    ver = f"{sys.version_info.major}.{sys.version_info.minor}{getattr(sys, 'abiflags', '')}"
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    if not soname.startswith("libpython") or ".so" not in soname:   # a static build: the usual shared twin
        soname = f"libpython{ver}.so.1.0"
    dirs = [sysconfig.get_config_var("LIBDIR") or "", os.path.join("/usr/lib", sysconfig.get_config_var("MULTIARCH") or "")]
    path = next((os.path.join(d, soname) for d in dirs if d and os.path.isfile(os.path.join(d, soname))), "")
    return path, soname


def build_shim(out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    path, soname = libpython()
    subprocess.run([ccompile.compiler(), "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra", "-Werror",
                    f"-I{_fmpy_include()}", f"-I{HERE / 'fmi'}", f'-DHL_LIBPYTHON="{path}"',
                    f'-DHL_LIBPYTHON_SONAME="{soname}"', str(HERE / "shim" / "fmi2_shim.c"),
                    str(HERE / "fmi" / "hl_fmi.c"), "-o", str(out), "-ldl", "-Wl,-z,nodelete"],
                   check=True)
    return out


def _spec_json(table: tbl.Table, core_name: str) -> str:
    vs = [dict(name=v.name, section=v.section, index=v.index, type=v.type, start=v.start,
               unit=v.unit, description=v.description) for v in table.variables]
    return json.dumps({"model": table.model, "core": core_name, "variables": vs}, indent=1)


def _annotate_model_description(xml_bytes: bytes, table: tbl.Table) -> bytes:
    """Add units, ranges and descriptions from the table to pythonfmu's modelDescription."""
    root = ET.fromstring(xml_bytes)
    by_vr = {v.var.name: v for v in md.variables(table)}
    # FMI 2.0 element order: UnitDefinitions, TypeDefinitions, LogCategories, DefaultExperiment, ModelVariables
    children = list(root)
    first = next(i for i, el in enumerate(children) if el.tag in ("LogCategories", "DefaultExperiment", "ModelVariables"))
    root.insert(first, md.unit_definitions(md.real_units(table)))
    for sv in root.iter("ScalarVariable"):
        v = by_vr[sv.get("name")]
        sv.set("description", v.var.description)
        real = sv.find("Real")
        if real is not None:
            real.set("unit", v.var.unit)
            for k, text in v.bounds().items():
                real.set(k, text)
    va = md.vendor_annotations(table)   # FMI 2.0 order: ..., DefaultExperiment, VendorAnnotations, ModelVariables
    if va is not None:
        root.insert(list(root).index(root.find("ModelVariables")), va)
    svs = list(root.find("ModelVariables"))
    md.fmi2_model_structure(root.find("ModelStructure"), [(sv.get("name"), sv.get("causality")) for sv in svs])
    return md.to_bytes(root)


def slave_module(table: tbl.Table) -> str:
    """The FMU's slave module, generated: the shared base slave, then the component's class
    (its name the model identifier, its description the table's; nothing else differs).

    pythonfmu (0.7.0) corrupts reference counts when the slave class derives
    from a class imported from another module of the FMU's resources (seen
    as a crash in a later garbage collection of the host), so the base is
    part of the module, not imported.  The module name carries a content hash: FMUs of
    different hydroleg versions never share a module in one interpreter.
    """
    base = (HERE / "slave_base.py").read_text()
    return (base + f"\n\n# ---- generated by hydroleg.fmus.build from {table.model}.toml ----\n"
            f"class {table.model}(CoreSlave):\n    description = {table.description!r}\n")


def build_fmu(component_dir: Path, out_dir: Path = FMU_DIR, shim: Path | None = None) -> Path:
    from pythonfmu.builder import FmuBuilder

    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="hydroleg_build_") as td:
        work = Path(td)
        lib, table = ccompile.compile_core(component_dir, work / "core")
        model = table.model
        module = slave_module(table)
        digest = hashlib.sha256(module.encode() + _digest(lib, *component_dir.glob("*.toml")).encode()).hexdigest()[:10]
        stage = work / "stage"
        stage.mkdir()
        core_name = f"{model}_core_{digest}.so"
        shutil.copy2(lib, stage / core_name)
        (stage / f"{model}.json").write_text(_spec_json(table, core_name))
        script = work / f"{model}_{digest}.py"
        script.write_text(module)
        try:
            fmu = FmuBuilder.build_FMU(script, dest=work, project_files=sorted(stage.iterdir()),
                                       needsExecutionTool=False, canGetAndSetFMUstate=True,
                                       canSerializeFMUstate=True)
        finally:
            sys.modules.pop(script.stem, None)
        shim = shim or build_shim(work / "shim.so")
        target = out_dir / f"{model}.fmu"
        with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                name = info.filename
                if name.startswith("binaries/") and not name.startswith("binaries/linux64/"):
                    continue  # no C core for that platform: do not ship it
                data = zin.read(name)
                if name == "modelDescription.xml":
                    data = _annotate_model_description(data, table)
                if name == f"binaries/linux64/{model}.so":
                    zout.writestr(f"binaries/linux64/{model}_pythonfmu.so", data)
                    zout.write(shim, f"binaries/linux64/{model}.so")
                    continue
                zout.writestr(name, data)
    return target


def build_all(out_dir: Path = FMU_DIR) -> list[Path]:
    with tempfile.TemporaryDirectory(prefix="hydroleg_shim_") as td:
        shim = build_shim(Path(td) / "shim.so")
        return [build_fmu(d, out_dir, shim) for d in component_dirs()]


def main() -> None:
    for p in build_all():
        print(f"built {p}")


if __name__ == "__main__":
    main()
