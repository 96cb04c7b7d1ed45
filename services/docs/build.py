"""``millsim docs``: write (or ``--check``) the README's generated regions and figures from fresh runs."""

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from services.docs.markdown import Section
from services.docs.regions import DocsError, drift, regions, replace_regions
from services.docs.sections import readme_sections


@dataclass(frozen=True)
class DocsOutcome:
    """What a build wrote, or in a check what no longer holds (one line per drifted line)."""

    written: list[str]
    drifted: dict[str, list[str]]


def fresh_design_cache() -> None:
    """Point the design cache at an empty directory: the README shows what the code computes today, not
    what an earlier design left on disk. Must run before the first design of the process."""
    os.environ["MILLSIM_CACHE_DIR"] = tempfile.mkdtemp(prefix="millsim-docs-cache-")


def build_docs(root: Path, *, check: bool = False, sections: list[Section] | None = None) -> DocsOutcome:
    """Render every section; write the README and figures, or with ``check`` compare and write nothing."""
    readme = root / "README.md"
    text = readme.read_text()
    present = regions(text)
    sections = readme_sections(root) if sections is None else sections
    missing = [s.name for s in sections if s.name not in present]
    if missing:
        raise DocsError(f"README: no region for {', '.join(missing)}")
    bodies = {s.name: s.render() for s in sections}
    if check:
        drifted = {}
        for s in sections:
            problems = drift(present[s.name], bodies[s.name], s.tolerance, s.columns)
            if problems:
                drifted[s.name] = problems
        return DocsOutcome([], drifted)
    readme.write_text(replace_regions(text, bodies))
    written = ["README.md"]
    for s in sections:
        if s.figure is not None:
            s.figure(root / "docs")
            written.append(f"docs/ ({s.name})")
    return DocsOutcome(written, {})


def report_outcome(outcome: DocsOutcome) -> str:
    """One line per drifted README line, or what was written."""
    if outcome.drifted:
        return "\n".join(f"docs:{name}: {line}" for name, lines in outcome.drifted.items() for line in lines)
    return "wrote " + ", ".join(outcome.written) if outcome.written else "README matches the code"


def require_no_drift(outcome: DocsOutcome) -> None:
    if outcome.drifted:
        raise DocsError("README differs from the code (run `make docs`):\n" + report_outcome(outcome))
