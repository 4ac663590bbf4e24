"""The layers of docs/architecture.md hold: no module imports a module of a layer above its own,
no two modules import each other (directly or through others), no function under ssp/ is
longer than about 80 lines."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TREES = {"fmus": "hydroleg.fmus", "ssp": "hydroleg.ssp", "components": "hydroleg.components"}
# (layer, module-name prefixes), bottom first; the longest matching prefix decides
LAYERS = [
    (0, ("hydroleg.fmus.paths", "hydroleg.fmus.toolchain")),
    (1, ("hydroleg.fmus", "hydroleg.components")),
    (2, ("hydroleg.ssp.archive", "hydroleg.ssp.reader", "hydroleg.ssp.packing", "hydroleg.ssp.names",
         "hydroleg.ssp.builder", "hydroleg.ssp.systems")),   # systems: ssp/systems/<name>/build_system.py
    (3, ("hydroleg.ssp.binding",)),
    (4, ("hydroleg.ssp.masters", "hydroleg.ssp.master", "hydroleg.ssp.kernel", "hydroleg.ssp.recorder",
         "hydroleg.ssp.metrics")),
    (5, ("hydroleg.ssp.references", "hydroleg.ssp.experiments", "hydroleg.ssp.tools", "hydroleg.ssp.bench",
         "hydroleg.ssp.soak", "hydroleg.ssp.interop", "hydroleg.ssp.interop_ecco", "hydroleg.ssp.sweeps",
         "hydroleg.ssp.report", "hydroleg.ssp.discovery", "hydroleg.ssp.api")),
    (6, ("hydroleg.ssp.cli", "hydroleg.ssp.public")),   # public: the package hydroleg itself (pyproject)
]
PACKAGE_INITS = {"hydroleg.fmus": 0, "hydroleg.ssp": 2}   # the packages' own __init__ modules
MAX_FUNCTION_LINES = 80


def modules() -> dict[str, Path]:
    out = {}
    for top, pkg in TREES.items():
        for f in (ROOT / top).rglob("*.py"):
            parts = list(f.relative_to(ROOT / top).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([pkg, *parts])] = f
    return out


MODULES = modules()


def layer(name: str) -> int:
    if name in PACKAGE_INITS:
        return PACKAGE_INITS[name]
    best = max(((len(p), lvl) for lvl, ps in LAYERS for p in ps if name == p or name.startswith(p + ".")),
               default=None)
    assert best is not None, f"{name} is in no layer: add it to LAYERS and to docs/architecture.md"
    return best[1]


def imports(name: str, path: Path) -> set[str]:
    """Our modules `name` imports (at any place in the file, lazily or not; not the imports for
    type annotations only, under `if TYPE_CHECKING:`)."""
    base = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    tree = ast.parse(path.read_text())
    typing_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                   and getattr(node.test, "id", getattr(node.test, "attr", None)) == "TYPE_CHECKING"
                   for n in ast.walk(node)}
    found = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            mod = ".".join(base[:len(base) - node.level + 1] + ([node.module] if node.module else [])) \
                if node.level else node.module
            subs = {f"{mod}.{a.name}" for a in node.names} & set(MODULES)
            found |= subs or {mod}
    return {m for m in found if m in MODULES and m != name}


GRAPH = {n: imports(n, p) for n, p in MODULES.items()}


@pytest.mark.parametrize("name", sorted(GRAPH))
def test_no_module_imports_a_layer_above_its_own(name):
    up = {m: layer(m) for m in GRAPH[name] if layer(m) > layer(name)}
    assert not up, f"{name} (layer {layer(name)}) imports {up}"


def test_no_import_cycle():
    from hydroleg.ssp.masters.graph import strongly_connected
    cycles = [sorted(c) for c in strongly_connected(GRAPH) if len(c) > 1]
    # a package's __init__ that re-exports its submodules is not a cycle of the code
    cycles = [c for c in cycles if not all(m == c[0] or m.startswith(c[0] + ".") for m in c)]
    assert not cycles, f"import cycles: {cycles}"


def test_no_function_under_ssp_is_longer_than_80_lines():
    long = []
    for f in (ROOT / "ssp").rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{f.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, long
