"""Running the service on uvicorn: the address check (a token off loopback) and the server itself."""

from __future__ import annotations

import ipaddress
import os

from binpick.errors import InputError
from binpick.service.app import ServiceSettings, create_app
from binpick.service.pipeline import PickPipeline

__all__ = ["TOKEN_VARIABLE", "is_loopback", "serve", "token_for"]

TOKEN_VARIABLE = "BINPICK_TOKEN"
"""The environment variable ``binpick serve`` reads the token from when ``--token`` is not given."""


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and the loopback addresses (127.0.0.0/8, ::1)."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def token_for(host: str, token: str | None) -> str | None:
    """The token to require: ``token``, else ``$BINPICK_TOKEN``; None only on a loopback address.

    Raises
    ------
    InputError
        ``host`` is not loopback and no token is given.
    """
    token = token or os.environ.get(TOKEN_VARIABLE) or None
    if token is None and not is_loopback(host):
        msg = (
            f"binding {host} lets other machines call the service: give a token (--token or "
            f"{TOKEN_VARIABLE}=...), which every request must then send as 'Authorization: Bearer <token>'"
        )
        raise InputError(msg)
    return token


def serve(pipeline: PickPipeline, settings: ServiceSettings, *, host: str = "127.0.0.1", port: int = 8734) -> None:
    """Serve ``pipeline`` over HTTP until interrupted (uvicorn, one process, ``settings.workers`` pipelines)."""
    import uvicorn

    app = create_app(pipeline, settings)
    # bounds the connections held at once, so a flood is answered 503 by uvicorn rather than held open
    limit = settings.workers + settings.queue_size + 32
    uvicorn.run(app, host=host, port=port, log_level="warning", limit_concurrency=limit, timeout_keep_alive=30)
