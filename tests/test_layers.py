"""The dependency rules of STYLE.md: the library never imports the runtime, and each I/O library has one adapter."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def _modules(package: str):
    return sorted((ROOT / package).rglob("*.py"))


def test_library_does_not_import_the_runtime_or_io():
    forbidden = ("services", "zenoh", "mcap", "fastapi", "uvicorn", "threading", "socket", "dask")
    for path in _modules("millsim"):
        bad = {n for n in _imports(path) if n.split(".")[0] in forbidden}
        assert not bad, (path, bad)


def test_physics_does_not_import_control_or_simulation():
    for path in _modules("millsim/physics"):
        bad = {n for n in _imports(path) if n.startswith(("millsim.control", "millsim.sim", "millsim.scenario"))}
        assert not bad, (path, bad)


def test_simulation_does_not_import_scenarios():
    for path in _modules("millsim/sim"):
        assert not {n for n in _imports(path) if n.startswith("millsim.scenario")}, path


def test_one_adapter_per_io_library():
    owners = {
        "zenoh": {"services/bus/zenoh_bus.py"},
        "mcap": {"services/archive/writer.py", "services/archive/reader.py"},
    }
    for lib, allowed in owners.items():
        users = {
            str(p.relative_to(ROOT))
            for p in _modules("services") + _modules("millsim")
            if any(n.split(".")[0] == lib for n in _imports(p))
        }
        assert users <= allowed, (lib, users)
