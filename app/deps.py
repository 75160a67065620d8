"""Dependencies of the routes (``Annotated`` aliases)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.service import RegionService
from app.settings import Settings, get_settings

__all__ = ["SettingsDep", "ServiceDep", "get_service"]


def get_service(request: Request) -> RegionService:
    """The application's :class:`~app.service.RegionService`."""
    service: RegionService = request.app.state.service
    return service


SettingsDep = Annotated[Settings, Depends(get_settings)]
ServiceDep = Annotated[RegionService, Depends(get_service)]
