"""The Celery configuration the API (which only sends tasks, by name) and the workers share.

Tuned for long CPU jobs (DESIGN.md): a task is acknowledged only when it finished, a worker that
dies hands its task back, each worker process takes one task at a time, and Redis does not hand a
running task to a second worker before `visibility_timeout` has passed.
"""
from __future__ import annotations

from celery import Celery

from services.settings import Settings

RUN_JOB = "vpr.run_job"
RUN_STATION = "vpr.run_station"
SCAN_INBOXES = "vpr.scan_inboxes"
RECOVER_JOBS = "vpr.recover_jobs"
DELIVER_WEBHOOK = "vpr.deliver_webhook"


def control_queue(queue: str) -> str:
    """The queue of the service's own short tasks (webhooks, the inbox scan, the recovery sweep).

    They must not wait behind a backlog of jobs: on one queue, a finished job's webhook was sent
    only after every job queued before it had run (hours, in a bulk cleanup), and so were the
    sweeps. Workers consume both queues and always look at the control queue first
    (`queue_order_strategy="priority"` in make_celery), so a control task runs after at most the
    job a worker is busy with. Taking the queues in turn (kombu's default) was not enough: the
    beat's periodic tasks queue up on the control queue during a long job, expired or not, and
    each one cost the webhook behind it one more job.
    """
    return f"{queue}.control"


def worker_queues(queue: str) -> str:
    """A worker's `-Q` argument: the control queue and the job queue."""
    return f"{control_queue(queue)},{queue}"


def make_celery(settings: Settings, name: str = "vpr") -> Celery:
    app = Celery(name, broker=settings.redis_url)
    # "priority": the queues in the worker's -Q order, control queue first (see control_queue).
    transport = {"visibility_timeout": settings.visibility_timeout, "queue_order_strategy": "priority"}
    app.conf.update(
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        broker_transport_options=transport,
        result_backend=None,               # job state lives in the job records, not in Celery
        task_ignore_result=True,
        task_soft_time_limit=settings.job_soft_time_limit,
        task_time_limit=settings.job_hard_time_limit,
        task_default_queue=settings.queue,
        task_routes={RUN_JOB: {"queue": settings.queue}, RUN_STATION: {"queue": settings.queue},
                     SCAN_INBOXES: {"queue": control_queue(settings.queue)},
                     RECOVER_JOBS: {"queue": control_queue(settings.queue)},
                     DELIVER_WEBHOOK: {"queue": control_queue(settings.queue)}},
        task_serializer="json", accept_content=["json"],
        broker_connection_retry_on_startup=True,
        # A worker replaces its process after each long job: memory a 10M-point scan took is
        # returned to the system, and a leak cannot build up over months.
        worker_max_tasks_per_child=50,
        worker_hijack_root_logger=False,
        beat_schedule=beat_schedule(settings),
    )
    return app


def beat_schedule(settings: Settings) -> dict:
    # Expiring the periodic tasks keeps a backlog of them from piling up while workers are busy.
    schedule = {"recover-jobs": {"task": RECOVER_JOBS, "schedule": settings.recover_interval_seconds,
                                 "options": {"expires": settings.recover_interval_seconds}}}
    if settings.inbox_enabled:
        schedule["scan-inboxes"] = {"task": SCAN_INBOXES, "schedule": settings.inbox_interval_seconds,
                                    "options": {"expires": settings.inbox_interval_seconds}}
    return schedule
