"""The layer rules of docs/ARCHITECTURE.md, checked on the source text (ast, nothing imported).

hevems_cli/cli.py -> pipelines/ (the stage layer) -> the library in hevems_cli/ -> core.
- no library module imports `hevems_pipelines` (any import form, `importlib` strings included);
- no import cycle among the project's modules (top-level imports);
- `MlflowClient(...)` is constructed in hevems_cli/tracking/store.py only;
- `hydra._internal` is used by pipelines/hydra_internals.py only (the lab and the tests too);
- no function is longer than 80 lines, except numba kernels (`@njit` / `@jit`);
- the product (hevems_cli/, pipelines/) never imports the lab (hevems_dev/: docs generation, probes,
  sample rewriting; not in the wheel), and the tests' shared fixtures do not import the benchmarks.
Each test lists every offending file, so that one run shows all that is left to fix.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
# folder in the repository -> the package it is installed as (setup.py maps pipelines/ to hevems_pipelines)
PACKAGES = {"hevems_cli": "hevems_cli", "pipelines": "hevems_pipelines", "hevems_dev": "hevems_dev"}
LAB = "hevems_dev"  # the repository-only package (docs/ARCHITECTURE.md, "Product and lab")
CLI = "hevems_cli.cli"  # the top layer: the one library-side module allowed to import hevems_pipelines
TRACKING = "hevems_cli.tracking.store"
HYDRA_INTERNALS = "hevems_pipelines.hydra_internals"
HYDRA_PRIVATE = "hydra._internal"
MAX_FUNCTION_LINES = 80
NUMBA_DECORATORS = {"njit", "jit", "vectorize", "guvectorize", "stencil"}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    parts[0] = PACKAGES.get(parts[0], parts[0])
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def sources() -> dict[str, tuple[Path, ast.Module]]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).rglob("*.py")):
            out[module_name(path)] = (path, ast.parse(path.read_text(), filename=str(path)))
    return out


SOURCES = sources()


def _is_package(name: str) -> bool:
    path, _ = SOURCES[name]
    return path.name == "__init__.py"


def _absolute(module: str, node: ast.ImportFrom) -> str:
    """The absolute module an `ImportFrom` names (relative imports resolved against `module`)."""
    if not node.level:
        return node.module or ""
    base = module.split(".")
    base = base if _is_package(module) else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, node.module] if node.module else base)


def _string_start(node: ast.AST) -> str | None:
    """The literal text (or literal prefix of an f-string) of an importlib argument."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr) and node.values and isinstance(node.values[0], ast.Constant):
        return str(node.values[0].value)
    return None


def _call_name(node: ast.Call) -> str:
    f = node.func
    return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""


def imported_names(module: str, tree: ast.AST) -> list[tuple[int, str]]:
    """(line, module name) of every import anywhere in `tree`: statements, `importlib.import_module`
    and `__import__` with a literal (or f-string prefix) argument; `from X import Y` also yields
    X.Y, which is a module when Y is a submodule."""
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(module, node)
            found.append((node.lineno, base))
            found += [(node.lineno, f"{base}.{a.name}") for a in node.names if a.name != "*"]
        elif isinstance(node, ast.Call) and _call_name(node) in ("import_module", "__import__") and node.args:
            text = _string_start(node.args[0])
            if text is not None:
                found.append((node.lineno, text))
    return found


def _names_pipelines(name: str) -> bool:
    return name == "hevems_pipelines" or name.startswith("hevems_pipelines.")


def test_no_library_module_imports_the_stage_layer():
    offenders = [f"{path.relative_to(REPO)}:{line} imports {name}"
                 for module, (path, tree) in SOURCES.items()
                 if module.startswith("hevems_cli") and module != CLI
                 for line, name in imported_names(module, tree) if _names_pipelines(name)]
    assert not offenders, "library -> pipelines imports (only hevems_cli/cli.py may):\n" + "\n".join(offenders)


def _names(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def test_the_product_never_imports_the_lab():
    offenders = [f"{path.relative_to(REPO)}:{line} imports {name}"
                 for module, (path, tree) in SOURCES.items() if not _names(module, LAB)
                 for line, name in imported_names(module, tree) if _names(name, LAB)]
    assert not offenders, "hevems_cli/pipelines -> hevems_dev imports (the wheel has no hevems_dev):\n" + "\n".join(offenders)


def test_the_test_fixtures_do_not_import_the_benchmarks():
    path = REPO / "tests" / "conftest.py"
    names = [name for _, name in imported_names("conftest", ast.parse(path.read_text()))]
    assert "hevems_cli.ingest.synthetic" in names  # the fixture log's generator: the library's
    assert not [n for n in names if _names(n, "hevems_cli.bench")]


def test_the_import_scan_sees_the_lab_and_its_absence():
    tree = ast.parse("import hevems_dev.docs\nfrom hevems_cli import bench\n")
    names = [n for _, n in imported_names("x", tree)]
    assert _names(names[0], LAB) and not any(_names(n, LAB) for n in names[1:])
    assert any(_names(n, "hevems_cli.bench") for n in names) and not _names("hevems_dev_x", LAB)


def _top_level_imports(module: str, tree: ast.Module) -> set[str]:
    """Project modules imported when `module` is imported: statements outside functions and
    classes (inside top-level if/try too), but not under `if TYPE_CHECKING:`."""
    out: set[str] = set()
    stack: list[ast.AST] = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            stack += node.orelse
            continue
        if isinstance(node, ast.Import | ast.ImportFrom):
            out |= {name for _, name in imported_names(module, node) if name in SOURCES}
        elif isinstance(node, ast.If | ast.Try | ast.With):
            for field in ("body", "orelse", "finalbody", "handlers"):
                stack += getattr(node, field, [])
        elif isinstance(node, ast.ExceptHandler):
            stack += node.body
    out.discard(module)
    return out


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's algorithm (iterative); components of more than one module are import cycles."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    components: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    comp.append(member)
                    if member == node:
                        break
                components.append(sorted(comp))
    return components


def test_strongly_connected_finds_a_cycle_and_only_it():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert sorted(map(tuple, strongly_connected(graph))) == [("a", "b", "c"), ("d",), ("e",)]


def test_no_import_cycles():
    graph = {m: _top_level_imports(m, tree) for m, (_, tree) in SOURCES.items()}
    cycles = [c for c in strongly_connected(graph) if len(c) > 1]
    assert not cycles, "import cycles (top-level imports):\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_mlflow_client_is_made_in_tracking_only():
    offenders = [f"{path.relative_to(REPO)}:{node.lineno}"
                 for module, (path, tree) in SOURCES.items() if module != TRACKING
                 for node in ast.walk(tree)
                 if isinstance(node, ast.Call) and _call_name(node) == "MlflowClient"]
    assert not offenders, "MlflowClient(...) outside hevems_cli/tracking/store.py (use tracking.client()):\n" + \
        "\n".join(offenders)


def hydra_private_uses(module: str, tree: ast.AST) -> list[tuple[int, str]]:
    """(line, text) of every import of `hydra._internal` (any form) in `tree`, and of every string
    naming it (an `importlib` path held in a variable)."""
    names = [(line, name) for line, name in imported_names(module, tree)
             if name == HYDRA_PRIVATE or name.startswith(HYDRA_PRIVATE + ".")]
    strings = [(node.lineno, node.value) for node in ast.walk(tree)
               if isinstance(node, ast.Constant) and isinstance(node.value, str)
               and node.value.startswith(HYDRA_PRIVATE)]
    return names + strings


# this file names the rule's strings; the test of hydra_internals breaks Hydra on purpose
HYDRA_RULE_EXEMPT = {"test_architecture.py", "test_hydra_internals.py"}


def _scripts() -> dict[str, tuple[Path, ast.Module]]:
    """The project's modules (the lab's included) and its tests, parsed."""
    out = dict(SOURCES)
    for folder in ("tests",):
        for path in sorted((REPO / folder).rglob("*.py")):
            if path.name not in HYDRA_RULE_EXEMPT:
                out[f"{folder}:{path.relative_to(REPO)}"] = (path, ast.parse(path.read_text(), filename=str(path)))
    return out


def test_hydra_internals_is_the_only_user_of_hydras_private_api():
    scripts = _scripts()
    uses = {module: hydra_private_uses(module, tree) for module, (_, tree) in scripts.items()}
    assert uses[HYDRA_INTERNALS], "the scan finds nothing in pipelines/hydra_internals.py: it sees nothing"
    offenders = [f"{path.relative_to(REPO)}:{line} {text}" for m, (path, _) in scripts.items()
                 if m != HYDRA_INTERNALS for line, text in uses[m]]
    assert not offenders, f"{HYDRA_PRIVATE} outside pipelines/hydra_internals.py (add what you need there):\n" + \
        "\n".join(offenders)


@pytest.mark.parametrize("text, expected", [
    ("from hydra._internal.hydra import Hydra", True),
    ("import hydra._internal.utils as u", True),
    ("from hydra._internal import callbacks", True),
    ("import importlib\nimportlib.import_module('hydra._internal.utils')", True),
    ("M = 'hydra._internal.hydra'", True),
    ("from hydra.core.utils import run_job", False),
    ("import hydra", False),
])
def test_the_hydra_scan_sees_every_use(text, expected):
    assert bool(hydra_private_uses("hevems_pipelines.x", ast.parse(text))) is expected


def _is_numba_kernel(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    for dec in fn.decorator_list:
        target = dec.func if isinstance(dec, ast.Call) else dec
        name = target.id if isinstance(target, ast.Name) else getattr(target, "attr", "")
        if name in NUMBA_DECORATORS:
            return True
    return False


def long_functions(tree: ast.AST) -> list[tuple[str, int, int]]:
    """(name, first line, length) of every function (methods and nested ones too) longer than
    MAX_FUNCTION_LINES, from its `def` to its last line, numba kernels excepted."""
    return [(fn.name, fn.lineno, fn.end_lineno - fn.lineno + 1) for fn in ast.walk(tree)
            if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef) and not _is_numba_kernel(fn)
            and fn.end_lineno - fn.lineno + 1 > MAX_FUNCTION_LINES]


def test_long_functions_counts_def_to_last_line_and_skips_kernels():
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))  # def + 80 lines = 81
    tree = ast.parse(f"def long():\n{body}\n\n@njit(cache=True)\ndef kernel():\n{body}\n\n"
                     f"def short():\n{body.splitlines()[0]}\n")
    assert long_functions(tree) == [("long", 1, MAX_FUNCTION_LINES + 1)]


def test_no_function_longer_than_80_lines():
    offenders = [f"{path.relative_to(REPO)}:{line} {name}() is {length} lines"
                 for _, (path, tree) in SOURCES.items() for name, line, length in long_functions(tree)]
    assert not offenders, f"functions over {MAX_FUNCTION_LINES} lines (split them):\n" + "\n".join(offenders)


@pytest.mark.parametrize("text, expected", [
    ("import hevems_pipelines.dp", True),
    ("from hevems_pipelines import runner", True),
    ("from hevems_pipelines.runner import run_hydra", True),
    ("import importlib\nimportlib.import_module('hevems_pipelines.dp')", True),
    ("import importlib\nimportlib.import_module(f'hevems_pipelines.{stage}')", True),
    ("__import__('hevems_pipelines')", True),
    ("import hevems_pipelinesx", False),
    ("import pipelines", False),
    ("from hevems_cli import tracking", False),
])
def test_the_import_scan_sees_every_import_form(text, expected):
    names = [n for _, n in imported_names("hevems_cli.x", ast.parse(text))]
    assert any(_names_pipelines(n) for n in names) is expected
