"""``/reports/latest``: the newest nightly regression report (``index.html``, figures inside) under the
server's ``reports_dir``, as ``millsim regress --report DIR`` writes it."""

from pathlib import Path

from fastapi import APIRouter, HTTPException, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse

from services.api.deps import SettingsDep
from services.api.schemas import Problem

router = APIRouter(prefix="/reports", tags=["reports"])

REPORT_DEPTH = 3  # reports_dir/index.html, reports_dir/regress/index.html, reports_dir/2026/12-14/index.html


@router.get("/latest", response_class=FileResponse, responses={404: {"model": Problem}})
async def latest_report(settings: SettingsDep):
    """The most recently written regression report's HTML page."""
    report = await run_in_threadpool(newest_report, settings.reports_dir)
    if report is None:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND,
            f"reports: no regression report under {settings.reports_dir} "
            f"(millsim regress --report {settings.reports_dir / 'regress'} writes one)",
        )
    return FileResponse(report, media_type="text/html")


def newest_report(root: Path) -> Path | None:
    """The newest ``index.html`` at most ``REPORT_DEPTH`` folders below ``root`` that sits beside a
    ``summary.json`` (a regression report, not any page), or None."""
    found = [
        page
        for depth in range(REPORT_DEPTH + 1)
        for page in root.glob("/".join(["*"] * depth + ["index.html"]))
        if (page.parent / "summary.json").is_file()
    ]
    return max(found, key=lambda p: p.stat().st_mtime, default=None)
