"""The package's layers: the library (``swingup``) never imports the application
(``swingup.app``) or the benchmark harnesses; no module imports another's private names;
the modules import each other without cycles; the installed package holds no code of the
compared tools (crocoddyl, pinocchio, torch, Numba, CasADi)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "swingup"
FOREIGN = ("crocoddyl", "pinocchio", "torch", "pytorch_mppi", "numba", "casadi", "benchmarks")


def _modules() -> dict[str, Path]:
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


MODULES = _modules()


def _imports(path: Path) -> list[tuple[str, tuple[str, ...]]]:
    """(module, names) of every import in ``path``, at any depth (lazy imports count)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.module, tuple(a.name for a in node.names)))
        elif isinstance(node, ast.Import):
            found += [(a.name, ()) for a in node.names]
    return found


def _deps(name: str) -> set[str]:
    """The swingup modules ``name`` imports (a package's own submodules aside)."""
    deps = set()
    for module, names in _imports(MODULES[name]):
        for target in [f"{module}.{n}" for n in names] or [module]:
            target = target if target in MODULES else module
            if target in MODULES and target not in (name, "swingup"):
                if not target.startswith(name + "."):
                    deps.add(target)
    return deps


def _library() -> list[str]:
    return [m for m in MODULES if not m.startswith("swingup.app") and m != "swingup.__main__"]


@pytest.mark.parametrize("name", _library())
def test_the_library_imports_neither_the_app_nor_foreign_tools(name):
    for module, _ in _imports(MODULES[name]):
        assert not module.startswith("swingup.app"), f"{name} imports {module}"
        assert module.split(".")[0] not in FOREIGN, f"{name} imports {module}"


def test_no_module_ships_code_of_the_compared_tools():
    for name, path in MODULES.items():
        for module, _ in _imports(path):
            assert module.split(".")[0] not in FOREIGN, f"{name} imports {module}"


def test_no_module_imports_private_names_of_another():
    for name, path in MODULES.items():
        for module, names in _imports(path):
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            assert not (module.startswith("swingup") and private), f"{name}: {module} {private}"


def test_modules_import_each_other_without_cycles():
    graph = {name: _deps(name) for name in MODULES}
    done, path = set(), []

    def visit(name):
        if name in path:
            cycle = path[path.index(name) :] + [name]
            pytest.fail("import cycle: " + " -> ".join(cycle))
        if name in done:
            return
        path.append(name)
        for dep in sorted(graph[name]):
            visit(dep)
        path.pop()
        done.add(name)

    for name in sorted(graph):
        visit(name)
