"""A Python client of ``binpick serve``: send a pick's five images, get the grasp back.

>>> from binpick.client import PickClient  # doctest: +SKIP
>>> with PickClient("http://127.0.0.1:8734") as c:  # doctest: +SKIP
...     answer = c.pick(scene)  # a Scene, or a dict role -> (H, W) uint8/uint16 array
...     answer["grasp"]["position_mm"], answer["id"]
"""

from __future__ import annotations

import io
import os
import time
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np

from binpick.errors import BinpickError
from binpick.io.scene import PHOTOMETRIC_ROLES, STEREO_ROLES, Scene

__all__ = ["PickClient", "ServiceError", "encode_npz", "encode_png"]

ROLES = PHOTOMETRIC_ROLES + STEREO_ROLES


class ServiceError(BinpickError):
    """The service refused a request or could not be reached; ``status`` is the HTTP status (0: no answer)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(f"{message} (HTTP {status})" if status else message)
        self.status = status
        self.message = message


def _images(images: Scene | Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    src = images.images if isinstance(images, Scene) else images
    missing = [r for r in ROLES if r not in src]
    if missing:
        msg = f"a pick needs the images {', '.join(ROLES)}; missing {', '.join(missing)}"
        raise ServiceError(0, msg)
    return {r: np.asarray(src[r]) for r in ROLES}


def encode_npz(images: Scene | Mapping[str, np.ndarray]) -> bytes:
    """The five images as one uncompressed ``.npz`` (``photometric_0`` ... ``stereo_right``)."""
    buf = io.BytesIO()
    np.savez(buf, **{r.replace("/", "_"): a for r, a in _images(images).items()})
    return buf.getvalue()


def encode_png(image: np.ndarray) -> bytes:
    """One ``(H, W)`` uint8 or uint16 image as PNG bytes (lossless, its bit depth kept)."""
    import imageio.v3 as iio

    return bytes(iio.imwrite("<bytes>", np.asarray(image), extension=".png"))


class PickClient:
    """Calls one pick service.

    Parameters
    ----------
    url : str
        The service, e.g. ``http://127.0.0.1:8734``.
    token : str, optional
        Sent as ``Authorization: Bearer``; default ``$BINPICK_TOKEN``.
    timeout : float
        Seconds to wait for an answer (a pick queued behind others takes longer).
    retries : int
        How often a 429 (queue full) is retried, after the ``Retry-After`` the service gives.
    http : httpx.Client, optional
        The HTTP client to send through (e.g. FastAPI's ``TestClient`` of an application in this process);
        ``url`` and ``timeout`` are then its own.
    """

    def __init__(self, url: str = "http://127.0.0.1:8734", *, token: str | None = None, timeout: float = 120.0,
                 retries: int = 3, http: Any = None) -> None:
        import httpx

        token = token or os.environ.get("BINPICK_TOKEN") or None
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.url = url.rstrip("/")
        self.retries = retries
        self._owned = http is None  # a client handed in is its owner's to close
        if http is None:
            http = httpx.Client(base_url=self.url, headers=headers, timeout=timeout)
        else:
            http.headers.update(headers)
        self._http = http

    def __enter__(self) -> PickClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._owned:
            self._http.close()

    def _request(self, method: str, path: str, **kw: Any):
        import httpx

        for attempt in range(self.retries + 1):
            try:
                r = self._http.request(method, path, **kw)
            except httpx.HTTPError as e:
                msg = f"cannot reach the pick service at {self.url}: {e}; is 'binpick serve' running?"
                raise ServiceError(0, msg) from None
            if r.status_code == 429 and attempt < self.retries:
                time.sleep(min(float(r.headers.get("Retry-After", "1") or 1), 30.0))
                continue
            if r.status_code >= 400:
                try:
                    message = r.json().get("error", r.text)
                except ValueError:
                    message = r.text[:200]
                raise ServiceError(r.status_code, str(message))
            return r
        raise AssertionError("unreachable")  # the loop returns or raises

    def pick(
        self,
        images: Scene | Mapping[str, np.ndarray],
        *,
        frame: str | None = None,
        pose_format: str | None = None,
        encoding: Literal["npz", "png"] = "npz",
    ) -> dict:
        """Send the five images; the pick as ``result.json`` has it, with ``id``.

        Parameters
        ----------
        images : Scene or mapping of role to (H, W) uint8 or uint16 ndarray
            ``photometric/0..2``, ``stereo/left``, ``stereo/right``.
        frame, pose_format : str, optional
            As the service offers them (``GET /health`` lists them); None: the server's defaults.
        encoding : {'npz', 'png'}
            One uncompressed ``.npz`` body, or five PNG files in a multipart form.

        Raises
        ------
        ServiceError
            The service refused the request (its status and one-line reason) or could not be reached.
        """
        params = {k: v for k, v in (("frame", frame), ("pose_format", pose_format)) if v is not None}
        if encoding == "npz":
            body = encode_npz(images)
            r = self._request("POST", "/pick", params=params, content=body,
                              headers={"Content-Type": "application/x-npz"})
        elif encoding == "png":
            files = {r.replace("/", "_"): (f"{r.replace('/', '_')}.png", encode_png(a), "image/png")
                     for r, a in _images(images).items()}
            r = self._request("POST", "/pick", params=params, files=files)
        else:
            msg = f"encoding must be 'npz' or 'png', got {encoding!r}"
            raise ServiceError(0, msg)
        return r.json()

    def result(self, pick_id: str) -> dict:
        """A pick's answer again."""
        return self._request("GET", f"/picks/{pick_id}").json()

    def report(self, pick_id: str) -> str:
        """A pick's HTML report (made by the service on request)."""
        return self._request("GET", f"/picks/{pick_id}/report").text

    def health(self) -> dict:
        """``GET /health``."""
        return self._request("GET", "/health").json()

    def metrics(self) -> str:
        """``GET /metrics``: Prometheus text."""
        return self._request("GET", "/metrics").text
