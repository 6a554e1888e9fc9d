"""The service's refusals: each carries the HTTP status it answers with and a one-line message."""

from __future__ import annotations

from binpick.errors import InputError

__all__ = ["RequestError"]


class RequestError(InputError):
    """A request the service refuses, with the HTTP status of the answer (a 4xx).

    Parameters
    ----------
    status : int
        400 malformed, 401 no or wrong token, 404 unknown, 410 gone, 411 no length, 413 too large,
        415 unsupported format, 422 well formed but unusable, 429 queue full.
    message : str
        What was wrong and what to send instead.
    headers : dict, optional
        Extra response headers (``Retry-After`` on a 429).
    """

    def __init__(self, status: int, message: str, *, headers: dict[str, str] | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.headers = headers or {}
