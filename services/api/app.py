"""The FastAPI application: routes, the body-size limit, and one-line refusals on every path.

``create_app(settings, runtime)`` serves a runtime that is already started (``millsim serve`` and the
tests do this, so a bad setting fails before uvicorn starts); without ``runtime`` the app's lifespan
starts and stops one.
"""

import asyncio
from contextlib import asynccontextmanager
from importlib import metadata

from fastapi import FastAPI, HTTPException, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from millsim.errors import MillsimError
from millsim.validation import error_reason, location_text
from services.api.offline_docs import install_offline_docs
from services.api.routes import catalog, mill, probes, reports, runs, schedules, sweeps
from services.console.routes import install_console
from services.live.mill import MillBusy
from services.runs.queue import QueueFull, UnknownRun
from services.runtime import Runtime
from services.schedule_store import ScheduleNameTaken, UnknownSchedule
from services.settings import Settings

STATUS_OF = (
    (UnknownRun, status.HTTP_404_NOT_FOUND),
    (UnknownSchedule, status.HTTP_404_NOT_FOUND),
    (MillBusy, status.HTTP_409_CONFLICT),
    (ScheduleNameTaken, status.HTTP_409_CONFLICT),
    (QueueFull, status.HTTP_503_SERVICE_UNAVAILABLE),
)


def create_app(settings: Settings, runtime: Runtime | None = None) -> FastAPI:
    @asynccontextmanager
    async def lifespan(app: FastAPI):
        owned = runtime is None
        app.state.runtime = Runtime(settings) if owned else runtime
        if owned:
            await asyncio.to_thread(app.state.runtime.start)
        try:
            yield
        finally:
            if owned:
                await asyncio.to_thread(app.state.runtime.close)

    app = FastAPI(
        title="millsim",
        version=metadata.version("millsim"),
        lifespan=lifespan,
        docs_url=None,  # served by install_offline_docs, with local assets
        redoc_url=None,
        description="Hot strip finishing mill simulator: the live mill, schedules and batch runs. "
        "Units are in the field names; every refusal is one line in `detail`.",
    )
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_exception_handler(MillsimError, _millsim_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.include_router(schedules.router)
    app.include_router(mill.router)
    app.include_router(runs.router)
    app.include_router(sweeps.router)
    for router in (probes.router, catalog.router, reports.router):
        app.include_router(router)
    install_offline_docs(app)
    install_console(app)
    return app


async def _millsim_error(request: Request, exc: MillsimError) -> JSONResponse:
    code = next((c for kind, c in STATUS_OF if isinstance(exc, kind)), status.HTTP_422_UNPROCESSABLE_CONTENT)
    headers = {"Retry-After": str(exc.retry_after_s)} if isinstance(exc, QueueFull) else None
    return JSONResponse({"detail": str(exc)}, status_code=code, headers=headers)


def one_line(errors) -> str:
    """The first pydantic error of a request as ``field.path: reason`` (``millsim.validation``'s wording)."""
    err = errors[0]
    loc = list(err.get("loc", ()))
    if loc and loc[0] in ("body", "path", "query", "header") and len(loc) > 1:
        loc = loc[1:]
    more = len(errors) - 1
    return f"{location_text(loc) or 'body'}: {error_reason(err)}" + (f" (and {more} more)" if more else "")


async def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    return JSONResponse({"detail": one_line(exc.errors())}, status_code=status.HTTP_422_UNPROCESSABLE_CONTENT)


class BodySizeLimit:
    """413 for a request body above ``max_bytes``: by its Content-Length, or as it streams in."""

    def __init__(self, app, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope["headers"]).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_bytes:
            response = JSONResponse({"detail": self._line()}, status_code=status.HTTP_413_CONTENT_TOO_LARGE)
            return await response(scope, receive, send)
        received = 0

        async def limited_receive():
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    raise HTTPException(status.HTTP_413_CONTENT_TOO_LARGE, self._line())
            return message

        await self.app(scope, limited_receive, send)

    def _line(self) -> str:
        return f"body: larger than the limit of {self.max_bytes} bytes (max_body_bytes)"
