"""Bearer API keys: stored only as SHA-256 hashes, compared in constant time, one tenant per key."""
from __future__ import annotations

import hashlib
import hmac

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from services.settings import Settings

_bearer = HTTPBearer(auto_error=False, description="Authorization: Bearer KEY (from VPR_API_KEYS)")


def _digest(key: str) -> bytes:
    return hashlib.sha256(key.encode()).digest()


class KeyRing:
    """tenant per key hash. The plain keys are dropped once hashed."""

    def __init__(self, settings: Settings):
        self._tenants = [(_digest(key), tenant) for tenant, key in settings.tenant_keys().items()]

    @property
    def tenants(self) -> list[str]:
        return [tenant for _, tenant in self._tenants]

    def tenant_for(self, key: str) -> str | None:
        offered = _digest(key)
        found = None
        # Every stored hash is compared, so the time taken says nothing about which one matched.
        for digest, tenant in self._tenants:
            if hmac.compare_digest(offered, digest):
                found = tenant
        return found


def current_tenant(request: Request,
                   credentials: HTTPAuthorizationCredentials | None = Depends(_bearer)) -> str:
    if credentials is None or credentials.scheme.lower() != "bearer":
        raise HTTPException(401, "missing API key: send Authorization: Bearer KEY",
                            headers={"WWW-Authenticate": "Bearer"})
    tenant = request.app.state.keyring.tenant_for(credentials.credentials)
    if tenant is None:
        raise HTTPException(401, "unknown API key", headers={"WWW-Authenticate": "Bearer"})
    return tenant
