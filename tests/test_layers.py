"""The package's layering, checked on the source: ``control`` and ``perception`` never import
``sim`` or each other, nothing imports ``sim.cli``, there is no import cycle among the
package's modules (counting imports inside functions too), and an import inside a function is
only for an optional or slow-to-import dependency, with a comment saying why."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"control": "control", "perception": "perception", "sim": "sim", "data": "data"}
LAZY_OK = {
    "pybullet", "pybullet_data", "matplotlib", "dask", "distributed", "skfuzzy",
    "scipy", "pybullet_utils", "cv2", "rosbags", "mcap", "rerun", "nevergrad",
    "stereotrack.sim.output.rerun", "stereotrack.sim.output.calib_plots",
    "stereotrack.sim.worlds.pybullet", "stereotrack.sim.worlds.bullet",
    "stereotrack.sim.stereo_stage",
    "stereotrack.sim.output.plots", "stereotrack.sim", "stereotrack.sim.runner",
    "stereotrack.sim.cli",
}  # fmt: skip
"""Modules that may be imported inside a function: optional extras, or slow to import
(pybullet prints on import and takes its time; matplotlib, skfuzzy, scipy's submodules; the
bench imports cv2 where it measures what importing costs), and
the project's own modules that pull those in."""


def modules() -> dict[str, Path]:
    out = {}
    for top, folder in PACKAGES.items():
        for path in (ROOT / folder).rglob("*.py"):
            rel = path.relative_to(ROOT / folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out[".".join(["stereotrack", top, *parts])] = path
    return out


MODULES = modules()


def imports(path: Path, name: str) -> list[tuple[str, int, bool]]:
    """(imported module, line, inside a function) for every import of ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []

    def visit(node: ast.AST, nested: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = nested or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
            if isinstance(child, ast.Import):
                found.extend((a.name, child.lineno, nested) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    up = package.split(".")[: len(package.split(".")) - (child.level - 1)]
                    base = ".".join([*up, base] if base else up)
                for a in child.names:  # `from pkg import module` imports the module
                    sub = f"{base}.{a.name}"
                    found.append((sub if sub in MODULES else base, child.lineno, nested))
            elif not isinstance(child, ast.If) or not _is_type_checking(child):
                visit(child, inner)

    visit(tree, False)
    return found


def _is_type_checking(node: ast.If) -> bool:
    return isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"


def graph() -> nx.DiGraph:
    g = nx.DiGraph()
    for name, path in MODULES.items():
        g.add_node(name)
        for target, _, _ in imports(path, name):
            if target in MODULES and target != name:
                g.add_edge(name, target)
    return g


def test_the_sources_are_found():
    assert "stereotrack.sim.cli" in MODULES and "stereotrack.control.robot" in MODULES
    assert len(MODULES) > 50


@pytest.mark.parametrize("layer", ["control", "perception"])
def test_domain_layers_import_nothing_of_sim_or_each_other(layer):
    other = {"control": "perception", "perception": "control"}[layer]
    bad = [
        f"{name} imports {target} (line {line})"
        for name, path in MODULES.items()
        if name.startswith(f"stereotrack.{layer}")
        for target, line, _ in imports(path, name)
        if target.startswith(("stereotrack.sim", f"stereotrack.{other}"))
    ]
    assert not bad


def test_nothing_imports_the_cli():
    bad = [
        f"{name} (line {line})"
        for name, path in MODULES.items()
        for target, line, _ in imports(path, name)
        if target == "stereotrack.sim.cli"
        and name not in ("stereotrack.sim.cli", "stereotrack.sim.launch")  # the console script
    ]
    assert not bad


def test_no_import_cycles():
    cycles = list(nx.simple_cycles(graph()))
    assert not cycles, f"{len(cycles)} import cycle(s), e.g. {' -> '.join(cycles[0])}"


def test_imports_inside_functions_are_for_slow_or_optional_dependencies_and_say_why():
    bad = []
    for name, path in MODULES.items():
        lines = path.read_text(encoding="utf-8").splitlines()
        for target, line, nested in imports(path, name):
            if not nested:
                continue
            if (target not in LAZY_OK and target.split(".")[0] not in LAZY_OK) or not _said(
                lines, line
            ):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert not bad, "\n".join(bad)


def _said(lines: list[str], line: int) -> bool:
    """Whether an import at ``line`` (1-based), or the run of imports it ends, or the line
    above that run, carries a comment."""
    i = line - 1
    while True:
        if "#" in lines[i]:
            return True
        if i == 0 or not lines[i - 1].strip().startswith(("import ", "from ", "#")):
            return False
        i -= 1


def test_the_layering_checks_can_fail(tmp_path, monkeypatch):
    """The cycle finder and the import reader on a made-up package with a cycle."""
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("from stereotrack.sim import b\n")
    b.write_text("def f():\n    import stereotrack.sim.a\n")
    monkeypatch.setitem(MODULES, "stereotrack.sim.a", a)
    monkeypatch.setitem(MODULES, "stereotrack.sim.b", b)
    assert imports(a, "stereotrack.sim.a") == [("stereotrack.sim.b", 1, False)]
    assert imports(b, "stereotrack.sim.b") == [("stereotrack.sim.a", 2, True)]
    assert any(
        {"stereotrack.sim.a", "stereotrack.sim.b"} == set(c) for c in nx.simple_cycles(graph())
    )


if __name__ == "__main__":
    sys.exit(pytest.main([__file__]))
