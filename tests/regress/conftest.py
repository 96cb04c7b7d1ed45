"""Helpers of the regression tests: small scenario files in temporary suites, and the CLI's own arguments."""

import json
from pathlib import Path

import pytest
import yaml

from services.cli import build_parser
from tests.conftest import SCHEDULES


def regress_args(*argv: str, **hidden):
    """The Namespace ``millsim regress ARGV`` parses to, plus attributes set directly (``ismc_rho``)."""
    args = build_parser().parse_args(["regress", *argv])
    for name, value in hidden.items():
        setattr(args, name, value)
    return args


def isolated_doc(name: str, duration_s: float = 2.0, controllers=("hinf",), **extra) -> dict:
    """A short run of the paper's isolated looper 4 (one 7-state plant: fast to design and to simulate)."""
    return {
        "name": name,
        "schedule": str(SCHEDULES / "paper-table2.yaml"),
        "looper": 4,
        "duration_s": duration_s,
        "controllers": list(controllers),
        **extra,
    }


def write_scenario(directory: Path, doc, file_name: str | None = None) -> Path:
    path = directory / (file_name or f"{doc['name']}.yaml")
    path.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc, sort_keys=False))
    return path


def read_summary(report_dir: Path) -> dict:
    return json.loads((report_dir / "summary.json").read_text())


def cases_by_key(summary: dict) -> dict[tuple[str, str], dict]:
    return {(s["name"], c["key"]): c for s in summary["scenarios"] for c in s["cases"]}


@pytest.fixture
def suite_dir(tmp_path):
    d = tmp_path / "suite"
    d.mkdir()
    return d
