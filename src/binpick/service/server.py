"""Running the service on uvicorn: the address check (a token off loopback) and the server itself."""

from __future__ import annotations

import ipaddress
import os
import socket

from binpick.errors import InputError
from binpick.service.app import ServiceSettings, create_app
from binpick.service.pipeline import PickPipeline

__all__ = ["TOKEN_VARIABLE", "check_address", "is_loopback", "serve", "token_for"]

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


def check_address(host: str, port: int) -> None:
    """Bind ``host:port`` for a moment, so that a taken port or an unknown address is said in one line
    before the bundle is loaded.

    Raises
    ------
    InputError
        The address cannot be bound.
    """
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as e:
        msg = f"cannot resolve --host {host!r}: {e.strerror}"
        raise InputError(msg) from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(address)
        except OSError as e:
            msg = f"cannot listen on {host}:{port}: {e.strerror}; is another server running there? choose --port"
            raise InputError(msg) from None


def serve(pipeline: PickPipeline, settings: ServiceSettings, *, host: str = "127.0.0.1", port: int = 8734) -> None:
    """Serve ``pipeline`` over HTTP until interrupted (uvicorn, one process, ``settings.workers`` pipelines)."""
    import uvicorn

    app = create_app(pipeline, settings)
    # bounds the connections held at once, so a flood is answered 503 by uvicorn rather than held open
    limit = settings.workers + settings.queue_size + 32
    uvicorn.run(app, host=host, port=port, log_level="warning", limit_concurrency=limit, timeout_keep_alive=30)
