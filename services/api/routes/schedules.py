"""``/schedules``: store validated rolling schedules (JSON or YAML bodies) and read them back."""

from fastapi import APIRouter, Request, Response, status
from fastapi.concurrency import run_in_threadpool

from millsim.documents import parse_body
from millsim.errors import ScheduleError
from services.api.deps import Mutating, StoreDep
from services.api.schemas import Problem, ScheduleDetail, SchedulePublic

router = APIRouter(prefix="/schedules", tags=["schedules"])

_BODY_DOC = {
    "requestBody": {
        "required": True,
        "description": "a schedule document, as in schedules/*.yaml",
        "content": {
            "application/json": {"schema": {"type": "object"}},
            "application/yaml": {"schema": {"type": "object"}},
        },
    }
}
_REFUSALS = {
    401: {"model": Problem},
    409: {"model": Problem, "description": "another schedule has this name"},
    413: {"model": Problem},
    422: {"model": Problem},
}


def parse_document(body: bytes, content_type: str) -> dict:
    """The schedule document of a request body (``millsim.documents.parse_body``: YAML when the content type
    says so, JSON otherwise)."""
    document = parse_body(body, content_type, "body", ScheduleError)
    if not isinstance(document, dict):
        raise ScheduleError("schedule: expected a mapping at the top level")
    return document


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=SchedulePublic,
    dependencies=[Mutating],
    openapi_extra=_BODY_DOC,
    responses=_REFUSALS,
)
async def create_schedule(request: Request, response: Response, store: StoreDep):
    """Validate with ``millsim.schedule.parse_schedule`` and store; the same schedule keeps its id."""
    body = await request.body()
    content_type = request.headers.get("content-type", "application/json")
    item = await run_in_threadpool(lambda: store.add(parse_document(body, content_type)))
    response.headers["Location"] = f"/schedules/{item.id}"
    return item.public()


@router.get("", response_model=list[SchedulePublic])
async def list_schedules(store: StoreDep):
    return [item.public() for item in store.list()]


@router.get("/{schedule_id}", response_model=ScheduleDetail, responses={404: {"model": Problem}})
async def get_schedule(schedule_id: str, store: StoreDep):
    item = store.get(schedule_id)
    return {**item.public(), "document": item.document}
