"""``/runs``: batch runs of scenarios, faster than real time, with KPIs, archives and progress events."""

import asyncio
import json
import time

from fastapi import APIRouter, Request, Response, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, StreamingResponse

from services.api.bodies import DocumentRoute
from services.api.deps import JobsDep, Mutating, SettingsDep, StoreDep
from services.api.schemas import Problem, RunCreate, RunPublic
from services.runs.queue import FINISHED, UnknownRun
from services.runs.requests import prepare_run

router = APIRouter(prefix="/runs", tags=["runs"], route_class=DocumentRoute)

STREAM_POLL_S = 0.1
KEEPALIVE_S = 15.0


def public(record) -> dict:
    out = record.public()
    out["archive_url"] = f"/runs/{record.id}/archive" if record.status == "done" else None
    return out


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=RunPublic,
    dependencies=[Mutating],
    responses={
        401: {"model": Problem},
        413: {"model": Problem},
        422: {"model": Problem},
        503: {"model": Problem, "description": "queue full; see Retry-After"},
    },
)
async def create_run(body: RunCreate, response: Response, jobs: JobsDep, store: StoreDep, settings: SettingsDep):
    """Validate the scenario and its schedule, then queue it; 503 with Retry-After when the queue is full."""
    prepared = await run_in_threadpool(
        prepare_run,
        body.scenario,
        body.schedule,
        store.resolve_for_run,
        controllers=body.controllers,
        seeds=body.seeds,
        archive_rate_hz=body.archive_rate_hz,
        max_run_sim_s=settings.max_run_sim_s,
    )
    record = await run_in_threadpool(jobs.submit, prepared)
    response.headers["Location"] = f"/runs/{record.id}"
    return public(record)


@router.get("", response_model=list[RunPublic])
async def list_runs(jobs: JobsDep):
    return [public(r) for r in jobs.list()]


@router.get("/{run_id}", response_model=RunPublic, responses={404: {"model": Problem}})
async def get_run(run_id: str, jobs: JobsDep):
    return public(jobs.get(run_id))


@router.get("/{run_id}/archive", response_class=FileResponse, responses={404: {"model": Problem}})
async def get_archive(run_id: str, jobs: JobsDep):
    """The run's MCAP file (open it in Foxglove)."""
    return FileResponse(jobs.archive_path(run_id), media_type="application/x-mcap", filename=f"{run_id}.mcap")


@router.delete(
    "/{run_id}",
    response_model=RunPublic,
    dependencies=[Mutating],
    responses={
        204: {"description": "a finished run and its archive were deleted"},
        401: {"model": Problem},
        404: {"model": Problem},
    },
)
async def delete_run(run_id: str, jobs: JobsDep):
    """Cancel a queued or running run (200 with it), or delete a finished one and its archive (204)."""
    record = await run_in_threadpool(jobs.cancel_or_delete, run_id)
    if record is None:
        return Response(status_code=status.HTTP_204_NO_CONTENT)
    return public(record)


@router.get("/{run_id}/events", response_class=StreamingResponse, responses={404: {"model": Problem}})
async def run_events(run_id: str, request: Request, jobs: JobsDep):
    """Server-sent events: one per change of status or progress (event name = status), until it finishes."""
    jobs.get(run_id)  # 404 before the stream starts
    return sse_response(progress_stream(run_id, request, jobs))


async def progress_stream(run_id: str, request: Request, jobs, kind: str = "run"):
    """Server-sent events of one run (or sweep) of the queue: one per change, until it finishes or is deleted."""
    version, last_sent = -1, time.monotonic()
    while True:
        try:
            record = jobs.get(run_id, kind)
        except UnknownRun:
            yield _sse("deleted", {"id": run_id, "status": "deleted"})
            return
        if record.version != version:
            version, last_sent = record.version, time.monotonic()
            yield _sse(
                record.status,
                {"id": record.id, "status": record.status, "progress": record.progress, "message": record.message},
            )
        elif time.monotonic() - last_sent > KEEPALIVE_S:
            last_sent = time.monotonic()
            yield ": keepalive\n\n"
        if record.status in FINISHED or await request.is_disconnected():
            return
        await asyncio.sleep(STREAM_POLL_S)


def sse_response(stream) -> StreamingResponse:
    return StreamingResponse(
        stream, media_type="text/event-stream", headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}
    )


def _sse(event: str, data: dict) -> str:
    return f"event: {event}\ndata: {json.dumps(data)}\n\n"
