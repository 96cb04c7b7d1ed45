"""The dependency rules of STYLE.md: the library never imports the runtime, each I/O library has one adapter,
no package imports itself in a circle, and no module grows past what one reader holds in mind."""

import ast
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("millsim", "services")
MAX_LINES = 400


def _modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def _known_modules() -> frozenset[str]:
    return frozenset(_module_name(p) for package in PACKAGES for p in _modules(package))


def _imported_names(path: Path) -> set[str]:
    """Every module an ``import`` statement names, anywhere in the file (function-level imports too);
    ``from a import b`` names ``a.b`` as well, since ``b`` may be a module."""
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names.add(base)
            names |= {f"{base}.{a.name}" for a in node.names}
    return names


def _internal_imports(path: Path) -> set[str]:
    """The project modules a file imports: each imported name resolved to the longest known module."""
    known = _known_modules()
    found = set()
    for name in _imported_names(path):
        parts = name.split(".")
        for end in range(len(parts), 0, -1):
            candidate = ".".join(parts[:end])
            if candidate in known:
                found.add(candidate)
                break
    return found - {_module_name(path)}


def _import_graph() -> dict[str, set[str]]:
    return {_module_name(p): _internal_imports(p) for package in PACKAGES for p in _modules(package)}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _is_parent_import(a: str, b: str) -> bool:
    """A package's ``__init__`` running when a submodule is imported is not a dependency of the submodule."""
    return b.startswith(a + ".") or a.startswith(b + ".")


def test_no_import_cycles_including_function_level_imports():
    graph = _import_graph()
    graph = {v: {w for w in ws if not _is_parent_import(v, w)} for v, ws in graph.items()}
    assert _cycles(graph) == []


def test_cycle_finder_finds_a_cycle_through_a_function_level_import(tmp_path):
    # the check above is only worth something if it can fail: two modules that import each other, one of
    # them from inside a function, form a cycle
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from services.live import x\n")
    assert "services.live" in _imported_names(module)


def test_no_module_over_the_size_limit():
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for pkg in PACKAGES for p in _modules(pkg)}
    assert {path: n for path, n in sizes.items() if n > MAX_LINES} == {}


def test_library_does_not_import_the_runtime_or_io():
    forbidden = ("services", "zenoh", "mcap", "fastapi", "uvicorn", "threading", "socket", "dask")
    for path in _modules("millsim"):
        bad = {n for n in _imported_names(path) if n.split(".")[0] in forbidden}
        assert not bad, (path, bad)


def test_physics_does_not_import_control_or_simulation():
    for path in _modules("millsim/physics"):
        bad = {n for n in _imported_names(path) if n.startswith(("millsim.control", "millsim.sim", "millsim.scenario"))}
        assert not bad, (path, bad)


def test_simulation_does_not_import_scenarios():
    for path in _modules("millsim/sim"):
        assert not {n for n in _imported_names(path) if n.startswith("millsim.scenario")}, path


def test_one_adapter_per_io_library():
    owners = {
        "zenoh": ("services/bus/zenoh_bus.py",),
        "mcap": ("services/archive",),
        "foxglove": ("services/foxglove_live.py",),
        "playwright": (),  # a test tool: the browser tests use it, the package never does
    }
    for lib, allowed in owners.items():
        users = {
            str(p.relative_to(ROOT))
            for p in _modules("services") + _modules("millsim")
            if any(n.split(".")[0] == lib for n in _imported_names(p))
        }
        assert {u for u in users if not u.startswith(allowed)} == set(), (lib, users)
