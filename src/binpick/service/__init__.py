"""``binpick serve``: the pipeline as an HTTP service a robot cell calls (FastAPI on uvicorn, docs/service.md)."""

from binpick.service.app import ServiceSettings, create_app
from binpick.service.errors import RequestError
from binpick.service.pipeline import PickPipeline
from binpick.service.server import serve

__all__ = ["PickPipeline", "RequestError", "ServiceSettings", "create_app", "serve"]
