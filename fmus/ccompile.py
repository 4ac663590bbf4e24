"""Compile a component's C core with the system C compiler; ``compile_cached``: a helper C file
of the product compiled once into the build tree."""
from __future__ import annotations

import functools

import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

from . import paths, table as tbl

ROOT = paths.ROOT
COMMON = paths.COMMON
COMMON_SOURCES = ("hl_common.c", "hl_integrator.c", "hl_valve.c", "hl_pid.c", "hl_imc.c", "hl_line.c",
                  "hl_load.c")
from .toolchain import CFLAGS, compiler  # noqa: F401  (re-exported: the builders use ccompile.*)


def compile_core(component_dir: Path, out_dir: Path) -> tuple[Path, tbl.Table]:
    """Generate <Model>_vars.h and build <Model>_core.so into out_dir."""
    component_dir = Path(component_dir)
    tables = list(component_dir.glob("*.toml"))
    if len(tables) != 1:
        raise RuntimeError(f"{component_dir}: expected exactly one parameter table (*.toml)")
    table = tbl.load(tables[0])
    out_dir.mkdir(parents=True, exist_ok=True)
    gen = out_dir / "include"
    gen.mkdir(exist_ok=True)
    (gen / f"{table.model}_vars.h").write_text(tbl.c_header(table))
    sources = sorted(p for p in component_dir.glob("*.c"))
    if not sources:
        raise RuntimeError(f"{component_dir}: no C core (*.c)")
    lib = out_dir / f"{table.model}_core.so"
    cmd = [compiler(), *CFLAGS, f"-I{gen}", f"-I{COMMON}", *map(str, sources),
           *(str(COMMON / s) for s in COMMON_SOURCES), "-o", str(lib), "-lm"]
    subprocess.run(cmd, check=True)
    return lib, table


def compile_cached(source: Path | list[Path], out_dir: Path, extra_flags: tuple[str, ...] = (),
                   libs: tuple[str, ...] = (), depends: tuple[Path, ...] = (), stem: str | None = None) -> Path:
    """``source`` (one C file or several) as a shared library ``<stem>_<hash>.so`` in ``out_dir``
    (or, when that is not writable, in a temporary folder), compiled on first use: the hash is of
    the sources, the files they ``depends`` on (headers) and the flags, so a changed file or flag
    builds anew; written under a temporary name and renamed (atomic: concurrent first uses never
    load half a file).  ``stem``: default the first source's.  RuntimeError when it cannot."""
    sources = [Path(f) for f in (source if isinstance(source, (list, tuple)) else [source])]
    flags = [*CFLAGS, *extra_flags]
    blob = b"".join(Path(f).read_bytes() for f in (*depends, *sources)) + " ".join(flags).encode()
    digest = hashlib.sha256(blob).hexdigest()[:12]
    errors = []
    for d in (Path(out_dir), Path(tempfile.gettempdir()) / f"hydroleg_{Path(out_dir).name}"):
        lib = d / f"{stem or sources[0].stem}_{digest}.so"
        if lib.exists():
            return lib
        try:
            d.mkdir(parents=True, exist_ok=True)
            tmp = d / f".{lib.name}.{os.getpid()}"
            subprocess.run([compiler(), *flags, *map(str, sources), "-o", str(tmp), *libs], check=True,
                           capture_output=True, text=True)
            os.replace(tmp, lib)
            return lib
        except subprocess.CalledProcessError as e:
            errors.append(e.stderr.strip())
        except (OSError, RuntimeError) as e:
            errors.append(str(e))
    raise RuntimeError(f"cannot compile {', '.join(f.name for f in sources)}: {'; '.join(errors)}")


@functools.cache
def _built(model: str, build_dir: Path | None) -> tuple[Path, tbl.Table]:
    """The core of ``model`` compiled once per process (a pure function of the sources, memoised)."""
    return compile_core(component_dir(model), build_dir or paths.CORES_DIR / model)


def component_dir(model: str) -> Path:
    """The folder under components/ whose table is <model>.toml."""
    for d in sorted(paths.COMPONENTS.iterdir()):
        if (d / f"{model}.toml").exists():
            return d
    raise KeyError(f"no component with a table {model}.toml")


def load_core(model: str, params: dict | None = None, build_dir: Path | None = None):
    """A created C core (fmus.slave_base.CCore) of one component, outside any FMU:
    for benchmarks, references and tests.  Compiled once per process into
    build_dir (default paths.CORES_DIR/<model>); parameters = table defaults + params."""
    from .slave_base import CCore
    lib, table = _built(model, build_dir)
    core = CCore(str(lib))
    for v in table.parameters:
        core.p[v.index] = (params or {}).get(v.name, v.start)
    msg = core.create()
    if msg:
        raise ValueError(f"{model}: {msg}")
    return core, table
