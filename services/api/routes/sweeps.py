"""``/sweeps``: robustness sweeps through the run queue, with progress events and a downloadable report."""

from fastapi import APIRouter, Request, Response, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse

from services.api.bodies import DocumentRoute
from services.api.deps import JobsDep, Mutating, SettingsDep, StoreDep
from services.api.routes.runs import progress_stream, sse_response
from services.api.schemas import Problem, SweepCreate, SweepPublic
from services.runs.sweep_job import prepare_sweep

router = APIRouter(prefix="/sweeps", tags=["sweeps"], route_class=DocumentRoute)
KIND = "sweep"


def public(record) -> dict:
    done = record.status == "done"
    return {
        "id": record.id,
        "status": record.status,
        "progress": record.progress,
        "sweep": record.scenario,
        "created_utc": record.created_utc,
        "started_utc": record.started_utc,
        "finished_utc": record.finished_utc,
        "message": record.message,
        "summary": record.kpis,
        "report_url": f"/sweeps/{record.id}/report" if done else None,
        "members_url": f"/sweeps/{record.id}/members.csv" if done else None,
    }


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=SweepPublic,
    dependencies=[Mutating],
    responses={401: {"model": Problem}, 413: {"model": Problem}, 422: {"model": Problem}, 503: {"model": Problem}},
)
async def create_sweep(body: SweepCreate, response: Response, jobs: JobsDep, store: StoreDep, settings: SettingsDep):
    """Check the sweep (every corner of its hypercube through the schedule validation), then queue it."""
    overrides = {"vary": body.vary, "samples": body.samples, "controllers": body.controllers, "seed": body.seed}
    prepared = await run_in_threadpool(
        prepare_sweep, body.sweep, overrides, body.schedule, store.resolve_for_run, settings.max_sweep_sim_s
    )
    record = await run_in_threadpool(jobs.submit, prepared)
    response.headers["Location"] = f"/sweeps/{record.id}"
    return public(record)


@router.get("", response_model=list[SweepPublic])
async def list_sweeps(jobs: JobsDep):
    return [public(r) for r in jobs.list(KIND)]


@router.get("/{sweep_id}", response_model=SweepPublic, responses={404: {"model": Problem}})
async def get_sweep(sweep_id: str, jobs: JobsDep):
    return public(jobs.get(sweep_id, KIND))


@router.get("/{sweep_id}/report", response_class=FileResponse, responses={404: {"model": Problem}})
async def get_report(sweep_id: str, jobs: JobsDep):
    """The HTML report (figures inline)."""
    return FileResponse(jobs.sweep_file(sweep_id, "index.html"), media_type="text/html")


@router.get("/{sweep_id}/members.csv", response_class=FileResponse, responses={404: {"model": Problem}})
async def get_members(sweep_id: str, jobs: JobsDep):
    """Every member under every controller: its draws, noise seed, status and KPIs."""
    path = jobs.sweep_file(sweep_id, "members.csv")
    return FileResponse(path, media_type="text/csv", filename=f"sweep-{sweep_id}-members.csv")


@router.delete(
    "/{sweep_id}",
    response_model=SweepPublic,
    dependencies=[Mutating],
    responses={
        204: {"description": "a finished sweep and its report were deleted"},
        401: {"model": Problem},
        404: {"model": Problem},
    },
)
async def delete_sweep(sweep_id: str, jobs: JobsDep):
    """Cancel a queued or running sweep (200 with it), or delete a finished one and its report (204)."""
    record = await run_in_threadpool(jobs.cancel_or_delete, sweep_id, KIND)
    if record is None:
        return Response(status_code=status.HTTP_204_NO_CONTENT)
    return public(record)


@router.get("/{sweep_id}/events", responses={404: {"model": Problem}})
async def sweep_events(sweep_id: str, request: Request, jobs: JobsDep):
    """Server-sent events: one per change of status or progress (event name = status), until it finishes."""
    jobs.get(sweep_id, KIND)  # 404 before the stream starts
    return sse_response(progress_stream(sweep_id, request, jobs, KIND))
