"""``/health`` (the process answers) and ``/ready`` (the first coil is designed and the mill is rolling), for
the probes of a container orchestrator (``deploy/``)."""

from importlib import metadata

from fastapi import APIRouter, Response, status
from fastapi.concurrency import run_in_threadpool

from services.api.deps import MillDep, SettingsDep
from services.api.schemas import Health, Readiness

router = APIRouter(tags=["probes"])

NOT_READY = ("stopped", "faulted")  # the mill's statuses in which it serves no coil


@router.get("/health", response_model=Health)
async def health(settings: SettingsDep):
    """Liveness: the server answers. ``token_required`` tells a client whether mutations need the token."""
    return {"status": "ok", "version": metadata.version("millsim"), "token_required": settings.token() is not None}


@router.get("/ready", response_model=Readiness, responses={503: {"model": Readiness}})
async def ready(mill: MillDep, response: Response):
    """Readiness: 200 while a designed coil rolls, 503 before the first coil rolls or after the mill stopped."""
    state = await run_in_threadpool(mill.state)
    is_ready = bool(state["rolling"]) and state["status"] not in NOT_READY
    if not is_ready:
        response.status_code = status.HTTP_503_SERVICE_UNAVAILABLE
    reason = None if is_ready else state.get("last_error") or f"mill {state['status']}: no coil is rolling"
    return {"ready": is_ready, "status": state["status"], "coil": state["coil"], "reason": reason}
