"""Import rules, read from the source (ast): the ground tools see the vehicle only through
``quav_autopilot.api``, every name that module promises exists, and the project's modules import each
other without a cycle (imports inside functions included: a cycle hidden in a function is still one)."""
from __future__ import annotations

import ast
import importlib
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("quav_autopilot", "quav_sitl_plant", "quav_wire", "quav_config", "quav_telemetry", "gcs_tools")

#: Cycles that another change of issue 9 removes (the GCS side split into services: streams.py stops
#: importing from gcs.py). Any other cycle fails; an entry that no longer exists is reported, to delete.
KNOWN_CYCLES: set = set()      # none left


def module_files(root: Path = ROOT) -> dict[str, Path]:
    """Dotted module name -> file, for every module of the project's packages under `root`."""
    out = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def imported_names(module: str, path: Path) -> list[tuple[int, str]]:
    """(line, dotted name) of everything `module` imports, relative imports resolved; for
    ``from a import b`` the name is ``a.b`` (a submodule or an attribute of ``a``)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            out += [(node.lineno, f"{base}.{alias.name}") for alias in node.names]
    return out


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the project modules it imports (a name resolves to its longest module prefix)."""
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        targets = set()
        for _, name in imported_names(module, path):
            while name and name not in modules:
                name = name.rpartition(".")[0]
            if name and name != module:
                targets.add(name)
        graph[module] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, successors = work[-1]
            for nxt in successors:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = set()
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.add(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(frozenset(component))
    return found


def outside_the_api(modules: dict[str, Path], root: Path = ROOT) -> list[str]:
    """``file:line: name`` of every import of ``quav_autopilot`` by a gcs_tools module not via its api."""
    return [f"{path.relative_to(root)}:{line}: {name}"
            for module, path in modules.items() if module.split(".")[0] == "gcs_tools"
            for line, name in imported_names(module, path)
            if name.split(".")[0] == "quav_autopilot"
            and "quav_autopilot.api" not in (name, name.rpartition(".")[0])]


def test_gcs_tools_import_the_vehicle_only_through_its_api():
    bad = outside_the_api(module_files())
    assert not bad, "gcs_tools imports quav_autopilot other than through quav_autopilot.api:\n" + "\n".join(bad)


def test_the_api_check_sees_direct_nested_and_whole_package_imports(tmp_path):
    pkg = tmp_path / "gcs_tools"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from quav_autopilot.api import modes\n"
                              "def f():\n    from quav_autopilot.link import gcs\n"
                              "import quav_autopilot.guidance\nimport quav_autopilot\nfrom . import b\n")
    assert sorted(name for _, name in imported_names("gcs_tools.a", pkg / "a.py")) == [
        "gcs_tools.b", "quav_autopilot", "quav_autopilot.api.modes", "quav_autopilot.guidance",
        "quav_autopilot.link.gcs"]
    assert sorted(outside_the_api(module_files(tmp_path), tmp_path)) == [
        "gcs_tools/a.py:3: quav_autopilot.link.gcs", "gcs_tools/a.py:4: quav_autopilot.guidance",
        "gcs_tools/a.py:5: quav_autopilot"]


def test_every_name_the_api_promises_is_its_module_s_object():
    api = importlib.import_module("quav_autopilot.api")
    assert "FlightController" in api.__all__ and "modes" in api.__all__
    for name in api.__all__:
        module, attribute = api._ORIGIN[name]
        origin = importlib.import_module(module)
        assert getattr(api, name) is (getattr(origin, attribute) if attribute else origin), name
    with pytest.raises(AttributeError, match="no attribute 'GcsLink'"):
        api.GcsLink                                        # noqa: B018 (not part of the API)


def test_cycle_finder_finds_a_cycle_through_a_function_level_import(tmp_path):
    pkg = tmp_path / "gcs_tools"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import x\n")
    (pkg / "b.py").write_text("def x():\n    from . import a\n")
    (pkg / "c.py").write_text("from .a import x\n")
    assert cycles(import_graph(module_files(tmp_path))) == [frozenset({"gcs_tools.a", "gcs_tools.b"})]
    (pkg / "b.py").write_text("def x():\n    pass\n")
    assert cycles(import_graph(module_files(tmp_path))) == []


def test_no_import_cycle_among_the_project_s_packages():
    found = set(cycles(import_graph(module_files())))
    new = [sorted(c) for c in found - KNOWN_CYCLES]
    assert not new, f"import cycles: {new}"
    for gone in KNOWN_CYCLES - found:
        warnings.warn(f"KNOWN_CYCLES entry {sorted(gone)} no longer exists: delete it", stacklevel=1)
