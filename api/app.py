"""The HTTP API: `uvicorn api.app:app`. OpenAPI at /docs; every route but health needs a key."""
from __future__ import annotations

from fastapi import FastAPI

from api import routes_batches, routes_health, routes_jobs, routes_scans
from api.auth import KeyRing
from api.errors import install_error_handlers
from services.context import build_services
from services.settings import Settings, get_settings


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    app = FastAPI(title="vpr: reflection-ghost removal for LiDAR scans", version="1.0.0",
                  description="Upload terrestrial laser scans, run cleanup jobs, download cleaned clouds, "
                              "per-point labels and reports. Authorization: Bearer KEY.")
    app.state.services = build_services(settings)
    app.state.keyring = KeyRing(settings)
    install_error_handlers(app)
    for module in (routes_health, routes_scans, routes_jobs, routes_batches):
        app.include_router(module.router)

    @app.on_event("startup")
    def _bucket() -> None:
        try:
            app.state.services.store.ensure_bucket()
        except Exception:  # noqa: BLE001 - storage may come up after the API; /readyz reports it
            pass

    return app


app = create_app()
