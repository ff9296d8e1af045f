"""The shared objects one process needs (storage, records, Redis, a Celery producer, jobs), built
once from the settings."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from services.celery_config import make_celery
from services.coordination import Coordination
from services.jobs import Jobs
from services.records import Records
from services.settings import Settings, get_settings
from services.storage import ObjectStore


@dataclass
class Services:
    settings: Settings

    @cached_property
    def store(self) -> ObjectStore:
        return ObjectStore(self.settings)

    @cached_property
    def records(self) -> Records:
        return Records(self.store)

    @cached_property
    def coordination(self) -> Coordination:
        return Coordination(self.settings)

    @cached_property
    def celery(self):
        return make_celery(self.settings, name="vpr-producer")

    @cached_property
    def jobs(self) -> Jobs:
        return Jobs(self.store, self.records, self.coordination, self.celery)


def build_services(settings: Settings | None = None) -> Services:
    return Services(settings or get_settings())
