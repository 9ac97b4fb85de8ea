"""Errors of the pco client.

Every error the coordinator answers has the body ``{"error": {"code": ..., "message": ...}}``
(API.md, "Errors and access"); the client raises it as an :class:`ApiError` of the class of
its HTTP status, carrying the status, the server's ``code`` and its ``message`` unchanged.
Catch :class:`ApiError` for any of them, or a subclass for one family::

    try:
        c.job("nope")
    except pco.NotFound as e:
        print(e.status, e.code, e.message)   # 404 not_found no job nope
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Type

__all__ = [
    "ApiError",
    "ClientError",
    "BadRequest",
    "Unauthorized",
    "Forbidden",
    "NotFound",
    "MethodNotAllowed",
    "Conflict",
    "PayloadTooLarge",
    "UnsupportedMediaType",
    "ServerError",
    "Unavailable",
    "WaitTimeout",
    "UnsafeArchive",
]


class ApiError(Exception):
    """An error answered by the server.

    Attributes:
        status: the HTTP status code (e.g. 404).
        code: the server's machine-readable code (e.g. ``"not_found"``); a body that is not
            the API's error shape (a proxy's page, say) gives ``"http_<status>"``.
        message: the server's human-readable message; for invalid input it starts with
            the offending field, e.g. ``"band: invalid type: ..."``.
        body: the raw response text.
    """

    def __init__(self, status: int, code: str, message: str, body: str = "") -> None:
        super().__init__(f"{status} {code}: {message}")
        self.status = status
        self.code = code
        self.message = message
        self.body = body


class ClientError(ApiError):
    """A 4xx answer: the request was at fault."""


class BadRequest(ClientError):
    """400: malformed body, unknown or mistyped field, invalid experiment, band or options
    (code ``invalid_request`` or ``invalid_experiment``)."""


class Unauthorized(ClientError):
    """401: the coordinator has a token and the request's was missing or wrong."""


class Forbidden(ClientError):
    """403."""


class NotFound(ClientError):
    """404: no such job, campaign or route (code ``not_found``)."""


class MethodNotAllowed(ClientError):
    """405."""


class Conflict(ClientError):
    """409: e.g. cancelling a finished job, resuming one that is not failed or cancelled."""


class PayloadTooLarge(ClientError):
    """413: body over the cap, or a column over the workers' cap (code ``too_large``)."""


class UnsupportedMediaType(ClientError):
    """415: e.g. a campaign not sent as TOML."""


class ServerError(ApiError):
    """A 5xx answer: the server's fault."""


class Unavailable(ServerError):
    """503: shutting down, or a request that did not get its turn in time."""


_BY_STATUS: Dict[int, Type[ApiError]] = {
    400: BadRequest,
    401: Unauthorized,
    403: Forbidden,
    404: NotFound,
    405: MethodNotAllowed,
    409: Conflict,
    413: PayloadTooLarge,
    415: UnsupportedMediaType,
    503: Unavailable,
}


def error_class(status: int) -> Type[ApiError]:
    """The :class:`ApiError` subclass for an HTTP status."""
    if status in _BY_STATUS:
        return _BY_STATUS[status]
    if 400 <= status < 500:
        return ClientError
    if status >= 500:
        return ServerError
    return ApiError


def from_response(status: int, text: str, parsed: Optional[Any]) -> ApiError:
    """The error for a non-2xx answer: its status, and the body's code and message when
    the body has the API's error shape, else ``http_<status>`` and the text itself."""
    code, message = f"http_{status}", text.strip()[:500]
    if isinstance(parsed, dict) and isinstance(parsed.get("error"), dict):
        detail = parsed["error"]
        if isinstance(detail.get("code"), str):
            code = detail["code"]
        if isinstance(detail.get("message"), str):
            message = detail["message"]
    return error_class(status)(status, code, message, text)


class WaitTimeout(TimeoutError):
    """:meth:`pco.Client.wait` gave up before the job finished (the job goes on running).

    Attributes:
        job: the job as last seen.
    """

    def __init__(self, message: str, job: Dict[str, Any]) -> None:
        super().__init__(message)
        self.job = job


class UnsafeArchive(ValueError):
    """A report archive had a member that would land outside its folder (an absolute
    path, a ``..`` component) or that is not a plain file or folder (a link, a device);
    nothing was extracted."""
