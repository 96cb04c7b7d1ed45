"""``/mill``: the live mill's state, setpoints, controller switches and coil changes."""

import asyncio

from fastapi import APIRouter, HTTPException, status
from fastapi.concurrency import run_in_threadpool

from millsim.errors import UnknownLooper
from services.api.bodies import DocumentRoute
from services.api.deps import MillDep, Mutating, StoreDep
from services.api.schemas import (
    CoilAccepted,
    CoilCancelled,
    CoilChange,
    ControllerAccepted,
    ControllerUpdate,
    MillState,
    Problem,
    SetpointPublic,
    SetpointUpdate,
)
from services.live.coils import CoilPlan

router = APIRouter(prefix="/mill", tags=["mill"], route_class=DocumentRoute)

SETPOINT_TIMEOUT_S = 5.0  # the pacing thread applies a setpoint within one block; this is for a stuck mill
_REFUSALS = {401: {"model": Problem}, 404: {"model": Problem}, 409: {"model": Problem}, 422: {"model": Problem}}


@router.get("/state", response_model=MillState)
async def get_state(mill: MillDep):
    return await run_in_threadpool(mill.state)


@router.put("/loopers/{n}/setpoint", response_model=SetpointPublic, dependencies=[Mutating], responses=_REFUSALS)
async def put_setpoint(n: int, body: SetpointUpdate, mill: MillDep):
    """Range-checked by ``millsim.setpoint.apply_setpoint``, the same check as a Zenoh setpoint put."""
    _check_looper(mill, n)
    future = mill.request_setpoint(n, body.theta_deg, body.sigma_mpa, source="rest")
    try:
        applied = await asyncio.wait_for(asyncio.wrap_future(future), SETPOINT_TIMEOUT_S)
    except TimeoutError:
        raise HTTPException(
            status.HTTP_504_GATEWAY_TIMEOUT, f"mill: the setpoint was not applied within {SETPOINT_TIMEOUT_S:g} s"
        ) from None
    return {
        "looper": applied.looper,
        "theta_ref_deg": applied.theta_ref_deg,
        "sigma_ref_mpa": applied.sigma_ref_mpa,
        "t_s": applied.t_s,
    }


@router.put(
    "/loopers/{n}/controller",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=ControllerAccepted,
    dependencies=[Mutating],
    responses=_REFUSALS,
)
async def put_controller(n: int, body: ControllerUpdate, mill: MillDep):
    """Synthesise off the real-time loop, then switch bumplessly (``Simulation.switch_controller``)."""
    _check_looper(mill, n)
    return mill.request_controller(n, body.controller, source="rest")


@router.put(
    "/schedule",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=CoilAccepted,
    dependencies=[Mutating],
    responses=_REFUSALS,
)
async def put_schedule(body: CoilChange, mill: MillDep, store: StoreDep):
    """A coil change: trim and synthesis run in the design process; the mill switches when they are ready."""
    if body.schedule is not None:
        item = await run_in_threadpool(store.add, body.schedule)
    else:
        item = await run_in_threadpool(store.resolve, body.schedule_ref())
    plan = CoilPlan(item.schedule, item.id, item.document, body.controller, dict(body.loopers))
    pending = mill.request_coil(plan)
    return {"status": "synthesizing", **pending}


@router.delete(
    "/schedule/pending",
    response_model=CoilCancelled,
    dependencies=[Mutating],
    responses={401: {"model": Problem}, 404: {"model": Problem, "description": "no coil change is synthesizing"}},
)
async def cancel_schedule(mill: MillDep):
    """Cancel the coil change that is synthesizing: its design process is killed, the mill rolls on."""
    cancelled = await run_in_threadpool(mill.cancel_coil)
    if cancelled is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "schedule: no coil change is synthesizing")
    return {"status": "cancelled", **cancelled}


def _check_looper(mill, n: int) -> None:
    """404 for a looper the path names and the mill lacks (a body naming one is 422, as any other field)."""
    try:
        mill.check_looper(n)
    except UnknownLooper as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None
