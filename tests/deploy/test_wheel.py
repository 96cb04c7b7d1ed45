"""A wheel, not the editable checkout: built from a copy of the sources, installed into a fresh venv, and run
from a folder outside the repository, it still finds the shipped schedules, scenarios and baselines.

The fresh venv gets the wheel alone (``--no-deps``); its dependencies come from this venv's site-packages
through a ``.pth`` line, which adds them to ``sys.path`` without running this venv's editable finder, so
``services`` and ``millsim`` can only be the wheel's.
"""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

from tests.conftest import ROOT

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

SOURCES = ("pyproject.toml", "README.md", "millsim", "services", "schedules")


def _run(*args, cwd, **kwargs):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, check=False, **kwargs)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(python, millsim) of a fresh venv holding only the wheel."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in SOURCES:  # a copy: building writes build/ and *.egg-info next to the sources
        copy = shutil.copytree if (ROOT / name).is_dir() else shutil.copy2
        kwargs = {"symlinks": True, "ignore": shutil.ignore_patterns("__pycache__")} if copy is shutil.copytree else {}
        copy(ROOT / name, src / name, **kwargs)
    built = _run(sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp / "dist"), str(src), cwd=tmp)
    assert built.returncode == 0, built.stderr
    (wheel,) = (tmp / "dist").glob("millsim-*.whl")
    venv.create(tmp / "venv", with_pip=False)
    python = tmp / "venv" / "bin" / "python"
    pip = _run(sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q", str(wheel), cwd=tmp)
    assert pip.returncode == 0, pip.stderr
    site = _run(str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])", cwd=tmp)
    (Path(site.stdout.strip()) / "millsim-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    outside = tmp / "elsewhere"
    outside.mkdir()
    return python, tmp / "venv" / "bin" / "millsim", outside


def test_schedule_check_finds_a_shipped_schedule_by_name(installed):
    _, millsim, outside = installed
    out = _run(str(millsim), "schedule", "check", "medium", cwd=outside)
    assert out.returncode == 0, out.stderr
    f7 = next(line.split() for line in out.stdout.splitlines() if line.strip().startswith("F7"))
    assert f7[1:3] == ["4.00", "3.50"] and f7[-2] == "0.0305"  # medium's last pass and its trimmed slip


def test_the_installed_package_and_the_regression_defaults_are_the_wheels(installed):
    python, _, outside = installed
    probe = (
        "import json, services, millsim, services.shipped as s\n"
        "from services.cli import build_parser\n"
        "a = build_parser().parse_args(['regress'])\n"
        "print(json.dumps({'services': services.__file__, 'millsim': millsim.__file__, 'dirs': a.dirs,\n"
        "  'baselines': a.baselines, 'scenarios': sorted(p.stem for p in s.SCENARIOS_DIR.glob('*.yaml')),\n"
        "  'baseline_files': sorted(p.stem for p in s.BASELINES_DIR.glob('*.json'))}))\n"
    )
    out = _run(str(python), "-c", probe, cwd=outside)
    assert out.returncode == 0, out.stderr
    found = json.loads(out.stdout)
    venv_dir = str(python.parent.parent)
    assert found["services"].startswith(venv_dir) and found["millsim"].startswith(venv_dir)
    assert found["dirs"][0].startswith(venv_dir) and found["baselines"].startswith(venv_dir)
    shipped = sorted(p.stem for p in (ROOT / "schedules" / "scenarios").glob("*.yaml"))
    assert found["scenarios"] == shipped and found["baseline_files"] == shipped


def test_the_wheel_serves_the_console_and_the_api_docs_from_its_own_files(installed):
    python, _, outside = installed
    probe = (
        "import asyncio, json, httpx\n"
        "from services.api.app import create_app\n"
        "from services.console.routes import STATIC_DIR\n"
        "from services.settings import Settings\n"
        "app = create_app(Settings(port=0))\n"
        "async def get(paths):\n"
        "    async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url='http://t') as c:\n"
        "        return {p: (await c.get(p)).status_code for p in paths}\n"
        "paths = ['/', '/console/static/console.js', '/docs', '/docs-assets/swagger-ui-bundle.js',\n"
        "         '/docs-assets/redoc.standalone.js']\n"
        "print(json.dumps({'static': str(STATIC_DIR), 'status': asyncio.run(get(paths))}))\n"
    )
    out = _run(str(python), "-c", probe, cwd=outside)
    assert out.returncode == 0, out.stderr
    found = json.loads(out.stdout)
    assert found["static"].startswith(str(python.parent.parent))
    assert set(found["status"].values()) == {200}, found["status"]
