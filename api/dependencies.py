"""Per-request access to the process's shared objects."""
from __future__ import annotations

from fastapi import Request

from services.context import Services


def services(request: Request) -> Services:
    return request.app.state.services
