"""The HTTP service (the only package that imports FastAPI and pydantic): ``create_app``."""

from .app import create_app

__all__ = ["create_app"]
