"""Fixtures that start the real service (imported by conftest.py)."""
from __future__ import annotations

import numpy as np
import pytest

from tests.service_client import Api
from tests.stack import Stack


@pytest.fixture(scope="session")
def service(tmp_path_factory):
    """S3 server, one worker, beat and the API, for the whole session (tests that kill parts start
    stacks of their own)."""
    stack = Stack(tmp_path_factory.mktemp("stack"), VPR_MAX_UPLOAD_BYTES=str(40_000_000),
                  VPR_MAX_POINTS=str(2_500_000))
    try:
        stack.start_s3()
        stack.start_worker()
        stack.start_beat()
        stack.start_api()
        yield stack
    finally:
        stack.close()


@pytest.fixture
def acme(service) -> Api:
    return Api(service.url, "acme-key")


@pytest.fixture
def globex(service) -> Api:
    return Api(service.url, "globex-key")


@pytest.fixture(scope="session")
def room_scan(tmp_path_factory):
    from tests.conftest import mirror_room

    points, _ = mirror_room(seed=3)
    path = tmp_path_factory.mktemp("scans") / "room.npy"
    np.save(path, points.astype(np.float32))
    return path
