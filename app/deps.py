"""Dependencies of the routes (``Annotated`` aliases).

Both read the application's state and are ``async def``: FastAPI runs a plain ``def``
dependency in the threadpool (a thread hop per request), and a ``dependency_overrides``
entry makes it re-inspect the dependency's signature on every request.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.service import RegionService
from app.settings import Settings

__all__ = ["SettingsDep", "ServiceDep", "get_service", "get_app_settings"]


async def get_service(request: Request) -> RegionService:
    """The application's :class:`~app.service.RegionService`."""
    service: RegionService = request.app.state.service
    return service


async def get_app_settings(request: Request) -> Settings:
    """The application's :class:`~app.settings.Settings` (those passed to ``create_app``)."""
    settings: Settings = request.app.state.settings
    return settings


SettingsDep = Annotated[Settings, Depends(get_app_settings)]
ServiceDep = Annotated[RegionService, Depends(get_service)]
