"""Dependencies of the routes: the runtime's parts as ``Annotated`` aliases, and the token check."""

import hmac
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status

from services.live.mill import LiveMill
from services.runs.queue import RunQueue
from services.runtime import Runtime
from services.schedule_store import ScheduleStore
from services.settings import Settings


def get_runtime(request: Request) -> Runtime:
    return request.app.state.runtime


RuntimeDep = Annotated[Runtime, Depends(get_runtime)]


def get_settings(runtime: RuntimeDep) -> Settings:
    return runtime.settings


def get_mill(runtime: RuntimeDep) -> LiveMill:
    return runtime.mill


def get_jobs(runtime: RuntimeDep) -> RunQueue:
    return runtime.jobs


def get_store(runtime: RuntimeDep) -> ScheduleStore:
    return runtime.store


SettingsDep = Annotated[Settings, Depends(get_settings)]
MillDep = Annotated[LiveMill, Depends(get_mill)]
JobsDep = Annotated[RunQueue, Depends(get_jobs)]
StoreDep = Annotated[ScheduleStore, Depends(get_store)]


def require_token(request: Request, settings: SettingsDep) -> None:
    """With ``MILLSIM_API_TOKEN`` set, a mutating request needs ``Authorization: Bearer <token>``."""
    token = settings.token()
    if token is None:
        return
    scheme, _, given = request.headers.get("authorization", "").partition(" ")
    if scheme.lower() != "bearer" or not hmac.compare_digest(given.strip().encode(), token.encode()):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "authorization: a Bearer token is required (MILLSIM_API_TOKEN is set on this server)",
            headers={"WWW-Authenticate": "Bearer"},
        )


Mutating = Depends(require_token)
