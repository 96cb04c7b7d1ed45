"""Where the shipped data is: the schedules, scenarios and baselines installed with the package.

``services/schedules`` is a link to the repository's ``schedules/`` folder and is read as a package
resource, so a checkout (the editable install) reads and writes the repository's own files, the nightly
``--update-baselines`` included, while a wheel carries copies of them as package data.

>>> (SCENARIOS_DIR / "paper-fig5.yaml").is_file() and (BASELINES_DIR / "paper-fig5.json").is_file()
True
>>> find_schedule("medium") == find_schedule("medium.yaml") == SCHEDULES_DIR / "medium.yaml"
True
>>> find_schedule("../pyproject.toml") is None
True
"""

import re
from importlib import resources
from pathlib import Path

SCHEDULES_DIR = Path(str(resources.files("services") / "schedules")).resolve()
SCENARIOS_DIR = SCHEDULES_DIR / "scenarios"
SWEEPS_DIR = SCHEDULES_DIR / "sweeps"
BASELINES_DIR = SCHEDULES_DIR / "baselines"
DEFAULT_SCHEDULE = SCHEDULES_DIR / "paper-table2.yaml"
_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")  # a name, never a path: a request must not reach other files


def schedule_names() -> list[str]:
    """The file names of the shipped schedules, sorted."""
    return sorted(p.name for p in SCHEDULES_DIR.glob("*.yaml"))


def find_schedule(name: str) -> Path | None:
    """The shipped schedule called ``name`` (``medium`` or ``medium.yaml``), or None if there is none."""
    file_name = name if name.endswith((".yaml", ".yml")) else f"{name}.yaml"
    if not _NAME.fullmatch(name or "") or file_name not in schedule_names():
        return None
    return SCHEDULES_DIR / file_name


def find_shipped(directory: Path, name: str) -> Path | None:
    """The shipped file of ``directory`` called ``name`` (``paper-k-e`` or ``paper-k-e.yaml``), or None."""
    file_name = name if name.endswith((".yaml", ".yml")) else f"{name}.yaml"
    if not _NAME.fullmatch(name or "") or not (directory / file_name).is_file():
        return None
    return directory / file_name


def schedule_file(ref: str) -> Path:
    """``ref`` if it is a file; else the shipped schedule of that name, if there is one; else ``ref`` itself
    (so the reader's one-line refusal names what was given)."""
    path = Path(ref)
    if path.is_file():
        return path
    return find_schedule(ref) or path
