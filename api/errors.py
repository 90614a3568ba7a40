"""One error shape for every response: ``{"error": {"code", "message", "field"}}``.

An unexpected fault is a 500 with the request id (also in the ``X-Request-ID`` header and the log line
with the traceback); the response never carries the traceback. Redis away (a restart, a failover) is not
a fault of the request: a 503 with ``Retry-After`` (``store_unavailable`` for the job store,
``queue_unavailable`` for the broker), and the next request after Redis is back succeeds, since redis-py
reconnects by itself.
"""

from __future__ import annotations

import logging
import time
import uuid

import redis
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from kombu.exceptions import OperationalError as BrokerError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

log = logging.getLogger("tmt.api")

_HTTP_CODES = {
    400: "bad_request",
    401: "unauthorized",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    409: "conflict",
    413: "upload_too_large",
    415: "unsupported_media_type",
    422: "invalid_request",
    429: "too_many_requests",
}
RETRY_AFTER_S = "5"  # a Redis restart with its append-only file takes about a second


class ApiError(Exception):
    def __init__(self, status: int, code: str, message: str, field: str | None = None, headers=None) -> None:
        super().__init__(message)
        self.status, self.code, self.message, self.field, self.headers = status, code, message, field, headers


def not_found(what: str = "job") -> ApiError:
    return ApiError(404, "not_found", f"no such {what}")


def unavailable(code: str, what: str, why: str | None = None) -> ApiError:
    """A 503 for a dependency that is away for now (Redis, the storage volume); ``why`` must not name
    internal addresses (it is for reasons like "No space left on device")."""
    because = f" ({why})" if why else ""
    return ApiError(
        503,
        code,
        f"{what} is unavailable{because}; try again shortly",
        headers={"Retry-After": RETRY_AFTER_S},
    )


def error_response(
    status: int, code: str, message: str, field: str | None = None, headers=None
) -> JSONResponse:
    body = {"error": {"code": code, "message": message, "field": field}}
    return JSONResponse(body, status_code=status, headers=headers)


def request_id(request: Request) -> str:
    return getattr(request.state, "request_id", None) or "-"


class RequestContext:
    """ASGI middleware: a request id on every request (``X-Request-ID``, kept from the caller's when sent),
    the app's own time in ``Server-Timing`` (so a client can tell server time from network and client-side
    waits), and a JSON 500 with the id, never a traceback, for what no handler caught.

    Plain ASGI rather than ``@app.middleware("http")``: Starlette's ``BaseHTTPMiddleware`` runs every
    request through an extra task and memory stream, which under load cost more than the route itself.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        sent = dict(scope.get("headers") or ()).get(b"x-request-id", b"").decode("latin-1")
        rid = (sent or uuid.uuid4().hex)[:64]
        scope.setdefault("state", {})["request_id"] = rid
        started = time.perf_counter()
        response_started = False

        async def send_with_headers(message: Message) -> None:
            nonlocal response_started
            if message["type"] == "http.response.start":
                response_started = True
                app = f"app;dur={(time.perf_counter() - started) * 1000:.1f}".encode()
                headers = [(k, v) for k, v in message.get("headers", ()) if k.lower() != b"x-request-id"]
                timing = [v for k, v in headers if k.lower() == b"server-timing"]
                headers = [(k, v) for k, v in headers if k.lower() != b"server-timing"]
                headers.append((b"x-request-id", rid.encode("latin-1", "replace")))
                headers.append((b"server-timing", b", ".join([app, *timing])))
                message = {**message, "headers": headers}
            await send(message)

        try:
            await self.app(scope, receive, send_with_headers)
        except Exception:  # what no handler caught: log with the id, answer without the traceback
            log.exception(
                "unhandled error in %s %s [request %s]", scope.get("method"), scope.get("path"), rid
            )
            if response_started:
                raise  # too late for an error body; the server closes the connection
            response = error_response(
                500, "internal_error", f"an internal error occurred; quote request id {rid} when reporting it"
            )
            await response(scope, receive, send_with_headers)


def install(app: FastAPI) -> None:
    app.add_middleware(RequestContext)

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError):
        return error_response(exc.status, exc.code, exc.message, exc.field, exc.headers)

    @app.exception_handler(redis.ConnectionError)
    @app.exception_handler(redis.TimeoutError)
    async def _store_down(request: Request, exc: redis.RedisError):
        log.warning("job store unreachable in %s %s: %s", request.method, request.url.path, exc)
        err = unavailable("store_unavailable", "the job store")
        return error_response(err.status, err.code, err.message, None, err.headers)

    @app.exception_handler(BrokerError)
    async def _queue_down(request: Request, exc: BrokerError):
        log.warning("queue unreachable in %s %s: %s", request.method, request.url.path, exc)
        err = unavailable("queue_unavailable", "the job queue")
        return error_response(err.status, err.code, err.message, None, err.headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        first = exc.errors()[0] if exc.errors() else {"loc": (), "msg": "invalid request"}
        loc = [str(p) for p in first.get("loc", ()) if p not in ("body", "query", "path", "header")]
        field = ".".join(loc) or None
        message = f"{field}: {first['msg']}" if field else str(first["msg"])
        return error_response(422, "invalid_request", message, field)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        code = _HTTP_CODES.get(exc.status_code, "error")
        message = exc.detail if isinstance(exc.detail, str) else code.replace("_", " ")
        return error_response(exc.status_code, code, message, None, getattr(exc, "headers", None))
