"""The Celery app of the workers and of beat:
`celery -A worker.celery_app worker -Q vpr.control,vpr --concurrency=1` and `celery -A worker.celery_app beat`."""
from __future__ import annotations

from celery.signals import worker_process_init

from services.celery_config import make_celery
from services.settings import get_settings

settings = get_settings()
app = make_celery(settings, name="vpr-worker")
app.conf.imports = ("worker.tasks",)


@worker_process_init.connect
def _prepare_process(**_) -> None:
    """Each pool process loads the model before its first job and uses its share of the cores."""
    from worker.model_cache import bundle_for, set_threads

    set_threads(settings, processes=app.conf.worker_concurrency or 1)
    try:
        bundle_for(settings)
    except Exception:  # noqa: BLE001 - a missing model fails each job with the reason, not the pool
        pass
