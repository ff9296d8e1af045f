"""How failures of the parts behind the API become answers: never a 500 for someone else's outage."""
from __future__ import annotations

import redis
from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from kombu.exceptions import OperationalError

from model.errors import ScanInputError
from services.jobs import IdempotencyConflict
from services.storage import NotFound, StorageUnavailable


def install_error_handlers(app: FastAPI) -> None:
    def unavailable(request: Request, error: Exception) -> JSONResponse:
        return JSONResponse({"detail": f"service temporarily unavailable: {error}; retry later"},
                            status_code=503, headers={"Retry-After": "10"})

    app.add_exception_handler(StorageUnavailable, unavailable)
    app.add_exception_handler(redis.RedisError, unavailable)
    app.add_exception_handler(OperationalError, unavailable)
    app.add_exception_handler(NotFound, lambda r, e: JSONResponse({"detail": "not found"}, status_code=404))
    app.add_exception_handler(ScanInputError, lambda r, e: JSONResponse({"detail": str(e)}, status_code=422))
    app.add_exception_handler(IdempotencyConflict, lambda r, e: JSONResponse({"detail": str(e)}, status_code=409))
