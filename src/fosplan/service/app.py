"""The planning service: a FastAPI application over the planning workers.

Routes (all JSON; ``docs/service.md``):

``GET /v1/health``
    Liveness and readiness, without a token.
``GET /v1/paths``, ``GET /v1/model``
    The shipped paths (with their time-optimal durations) and the predictor's artifact.
``POST /v1/plan``
    Plan a transport for an observed package (:class:`~fosplan.service.schemas.PlanRequest`).
    An infeasible plan is a 200 with ``status: "infeasible"`` and the reason.
``POST /v1/plan/upload``
    The same with the cloud as a PLY or PCD file (multipart form).
``POST /v1/fos``
    The predicted FOS profile of a given trajectory.
``GET /v1/openapi.json``
    The OpenAPI schema.

Every route but health requires the bearer token when one is configured. Every error is
a JSON :class:`~fosplan.service.schemas.ErrorResponse` with a message: 401 (token), 413
(body over the limit), 422 (invalid request: the field, value, bound and unit), 503
(busy, retry) or 504 (over the request timeout). An internal error is a 500 whose
message names no internals (the traceback goes to the log).
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import PurePath
from typing import Annotated, Any, Final

from fastapi import APIRouter, Depends, FastAPI, File, Form, Request, UploadFile
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from pydantic import ValidationError as PydanticValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException

from fosplan import __version__
from fosplan.errors import FosplanError, ServiceBusyError, ValidationError
from fosplan.service.auth import TokenCheck
from fosplan.service.context import CellContext
from fosplan.service.jobs import JobOutcome
from fosplan.service.limits import BodySizeLimit
from fosplan.service.pool import PlanningPool
from fosplan.service.schemas import (
    ErrorResponse,
    FosRequest,
    FosResponse,
    HealthResponse,
    InlineObservation,
    ModelResponse,
    PathInfo,
    PathsResponse,
    PlanOptions,
    PlanRequest,
    PlanResponse,
)
from fosplan.service.settings import ServiceSettings

__all__ = ["create_app", "describe_errors"]

logger = logging.getLogger(__name__)

_ERRORS: Final[dict[int | str, dict[str, Any]]] = {
    code: {"model": ErrorResponse, "description": text} for code, text in (
        (401, "Missing or wrong bearer token."),
        (413, "Request body over the limit."),
        (422, "Invalid request: the message names the field, the value and the bound."),
        (503, "Busy or a worker was lost: retry."),
        (504, "Planning took longer than the request timeout."),
    )}
_MAX_SHOWN: Final = 60


def describe_errors(errors: list[Any]) -> tuple[str, str | None]:
    """One line per invalid field (at most three) of a pydantic error list.

    Parameters
    ----------
    errors : list of dict
        ``ValidationError.errors()`` or ``RequestValidationError.errors()``.

    Returns
    -------
    message : str
        ``observation.mass_estimate_kg = 'x': Input should be a valid number; ...``.
    field : str or None
        The first invalid field.
    """
    lines: list[str] = []
    first: str | None = None
    for err in errors:
        loc = [str(x) for x in err.get("loc", ()) if x != "body"]
        # union branches appear as tags ("list[...]", "EncodedCloud"); keep the keys
        key = ".".join(x for x in loc if "[" not in x and not x[:1].isupper()) or "body"
        first = first or key
        shown = ""
        value = err.get("input")
        if isinstance(value, str | int | float | bool) or value is None:
            text = repr(value)
            shown = " = " + (text if len(text) <= _MAX_SHOWN else text[:_MAX_SHOWN - 3] + "...")
        msg = str(err.get("msg", "invalid"))
        if err.get("type") == "missing":
            line = f"missing {key}"
        elif err.get("type") == "extra_forbidden":
            line = f"unknown key {key}"
        else:
            line = f"{key}{shown}: {msg}"
        if line not in lines:
            lines.append(line)
    more = f" (and {len(lines) - 3} more)" if len(lines) > 3 else ""
    return "; ".join(lines[:3]) + more, first


def _error(status: int, message: str, field: str | None = None,
           headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse({"message": message, "field": field, "status": status},
                        status_code=status, headers=headers)


def _answer(out: JobOutcome) -> Response:
    if out.kind == "ok":
        return Response(out.body, media_type="application/json")
    return _error(422, out.message, out.field)


def _install_handlers(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        message, field = describe_errors(list(exc.errors()))
        return _error(422, message, field)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else json.dumps(exc.detail)
        return _error(exc.status_code, detail, headers=getattr(exc, "headers", None))

    @app.exception_handler(ServiceBusyError)
    async def _busy(request: Request, exc: ServiceBusyError) -> JSONResponse:
        return _error(exc.status, str(exc), headers={"Retry-After": "1"})

    @app.exception_handler(FosplanError)
    async def _library(request: Request, exc: FosplanError) -> JSONResponse:
        status = 422 if isinstance(exc, ValidationError) else 400
        return _error(status, str(exc), getattr(exc, "field", None))

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception) -> JSONResponse:
        logger.exception("internal error on %s %s", request.method, request.url.path)
        return _error(500, "internal error of the planning service (a bug; the traceback is "
                           "in the service log)")


def _pool(request: Request) -> PlanningPool:
    pool = getattr(request.app.state, "pool", None)
    if pool is None or not pool.info:
        raise ServiceBusyError("the planning workers are starting; retry in a few seconds")
    return pool


def _upload_request(options: str, package: str, mass_estimate_kg: float,
                    point_cloud_frame: str, camera_to_tcp: str | None,
                    tcp_to_base: str | None) -> dict[str, Any]:
    """The multipart fields as the request document ``plan_quick`` takes."""
    def parsed(name: str, text: str | None) -> Any:
        if text is None:
            return None
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValidationError(f"{name}: not JSON ({exc.msg} at character {exc.pos})",
                                  field=name) from None

    doc = {"format": "fosplan-observation", "version": 3, "package": parsed("package", package),
           "mass_estimate_kg": mass_estimate_kg, "point_cloud_frame": point_cloud_frame}
    for name, text in (("camera_to_tcp", camera_to_tcp), ("tcp_to_base", tcp_to_base)):
        if text is not None:
            doc[name] = parsed(name, text)
    try:
        obs = InlineObservation.model_validate(doc)
        opts = PlanOptions.model_validate_json(options)
    except PydanticValidationError as exc:
        message, field = describe_errors(list(exc.errors()))
        raise ValidationError(message, field=field) from None
    return opts.model_dump(mode="json") | {"observation": obs.model_dump(mode="json")}


def create_app(settings: ServiceSettings | None = None, *,
               context: CellContext | None = None) -> FastAPI:
    """Build the service application.

    Parameters
    ----------
    settings : ServiceSettings, optional
        Default: ``ServiceSettings()`` (loopback, no token, two process workers per lane).
    context : CellContext, optional
        With ``settings.pool == "thread"``: a context to share (built at start if omitted).

    Returns
    -------
    FastAPI
        Its workers start with the application's lifespan (``uvicorn``, or
        ``with TestClient(app)``) and stop with it.
    """
    settings = settings if settings is not None else ServiceSettings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        pool = PlanningPool(settings, context)
        try:
            await asyncio.to_thread(pool.start)
            app.state.pool = pool
            logger.info("fosplan serve ready on %s:%d (%s, token %s)", settings.host,
                        settings.port, pool.kind,
                        "required" if settings.auth_required else "off: loopback only")
            yield
        finally:
            app.state.pool = None
            await asyncio.to_thread(pool.shutdown)

    app = FastAPI(title="fosplan planning service", version=__version__, lifespan=lifespan,
                  docs_url=None, redoc_url=None, openapi_url=None,
                  description="Fast and safe transport trajectories for deformable packages "
                              "held by suction cups (docs/service.md).")
    app.state.pool = None
    app.state.settings = settings
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    _install_handlers(app)
    timeout = float(settings.timeout_s)

    @app.get("/v1/health", response_model=HealthResponse, tags=["service"])
    async def health(request: Request) -> HealthResponse:
        """Liveness and readiness (no token needed)."""
        pool = getattr(request.app.state, "pool", None)
        return HealthResponse(status="ok" if pool is not None and pool.info else "starting",
                              version=__version__)

    protected = APIRouter(dependencies=[Depends(TokenCheck(settings.token))],
                          responses=_ERRORS)

    @protected.get("/v1/openapi.json", include_in_schema=False)
    async def openapi(request: Request) -> JSONResponse:
        return JSONResponse(request.app.openapi())

    @protected.get("/v1/paths", response_model=PathsResponse, tags=["planning"])
    async def paths(request: Request) -> PathsResponse:
        """The shipped paths, their time-optimal duration (s) and end joint positions (rad)."""
        info = _pool(request).info
        return PathsResponse(paths=[PathInfo(**p) for p in info["paths"]])

    @protected.get("/v1/model", response_model=ModelResponse, tags=["planning"])
    async def model(request: Request) -> ModelResponse:
        """The predictor: artifact digest, versions, active threshold, training report."""
        info = _pool(request).info
        m = info["model"]
        return ModelResponse(sha256=m["sha256"], kind=m["kind"],
                             format_version=m["format_version"],
                             fosplan_version=m["fosplan_version"], source=m["source"],
                             fos_model=info["fos_model"], threshold=info["threshold"],
                             summary=info["summary"], report=m["report"])

    @protected.post("/v1/plan", response_model=PlanResponse, tags=["planning"])
    async def plan(request: Request, body: PlanRequest) -> Response:
        """Plan a transport; an infeasible plan is a 200 with status "infeasible"."""
        pool = _pool(request)
        return _answer(await pool.plan(body.model_dump(mode="json"), None, timeout))

    @protected.post("/v1/plan/upload", response_model=PlanResponse, tags=["planning"])
    async def plan_upload(
        request: Request,
        cloud: Annotated[UploadFile, File(description="The cloud: a PLY or PCD file, m.")],
        package: Annotated[str, Form(description="The package document (JSON), as in "
                                                 "observation.json.")],
        mass_estimate_kg: Annotated[float, Form(description="Mass estimated after pickup, kg.")],
        options: Annotated[str, Form(description="PlanOptions (JSON): path or waypoints, "
                                                 "strategy, threshold, ...")],
        point_cloud_frame: Annotated[str, Form(description="tcp, camera or base.")] = "tcp",
        camera_to_tcp: Annotated[str | None, Form(description="Transform (JSON).")] = None,
        tcp_to_base: Annotated[str | None, Form(description="Transform (JSON).")] = None,
    ) -> Response:
        """Plan a transport with the cloud uploaded as a PLY or PCD file."""
        pool = _pool(request)
        doc = _upload_request(options, package, mass_estimate_kg, point_cloud_frame,
                              camera_to_tcp, tcp_to_base)
        suffix = PurePath(cloud.filename or "").suffix.lower()
        data = await cloud.read()
        return _answer(await pool.plan(doc, (data, suffix), timeout))

    @protected.post("/v1/fos", response_model=FosResponse, tags=["planning"])
    async def fos(request: Request, body: FosRequest) -> Response:
        """The predicted FOS (T, 4) of a given trajectory for an observed package."""
        pool = _pool(request)
        return _answer(await pool.fos(body.model_dump(mode="json"), timeout))

    app.include_router(protected)
    return app
