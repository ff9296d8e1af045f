"""`page`, the listing routes' paging over record ids, with records read side by side: the page
keeps the ids' order, skips records deleted meanwhile, filters, and its cursor walks every record
once."""
import random
import threading
import time
from dataclasses import dataclass

import pytest

from services import records
from services.records import page
from services.storage import NotFound


@dataclass
class Record:
    id: str
    state: str


def store_of(count: int, deleted=()):
    """Ids newest first, as Records.ids gives them, and a loader that answers in random order
    (each read sleeps a little) and raises NotFound for the deleted ones."""
    ids = sorted((f"id{n:05d}" for n in range(count)), reverse=True)
    lock, active, most = threading.Lock(), [0], [0]

    def load(record_id: str) -> Record:
        with lock:
            active[0] += 1
            most[0] = max(most[0], active[0])
        time.sleep(random.random() * 0.002)
        with lock:
            active[0] -= 1
        if record_id in deleted:
            raise NotFound(record_id)
        return Record(record_id, "failed" if int(record_id[2:]) % 7 == 0 else "succeeded")
    return ids, load, most


@pytest.mark.parametrize("limit", [1, 5, 50])
def test_the_cursor_walks_every_record_once_in_order(limit):
    ids, load, most = store_of(230, deleted={"id00100", "id00007"})
    seen, cursor = [], None
    while True:
        items, cursor = page(ids, load, limit, cursor)
        assert len(items) <= limit
        seen += [item.id for item in items]
        if cursor is None:
            break
    assert seen == [i for i in ids if i not in {"id00100", "id00007"}]
    assert most[0] > 1 or limit == 1           # reads went side by side


def test_a_filter_that_keeps_few_records_still_fills_the_page_in_order(monkeypatch):
    monkeypatch.setattr(records, "PAGE_MAX_ROUND", 16)
    ids, load, _ = store_of(1000)
    failed = [i for i in ids if int(i[2:]) % 7 == 0]
    items, cursor = page(ids, load, 20, None, lambda r: r.state == "failed")
    assert [r.id for r in items] == failed[:20] and cursor == failed[19]
    rest, cursor = page(ids, load, 1000, cursor, lambda r: r.state == "failed")
    assert [r.id for r in rest] == failed[20:] and cursor is None


def test_a_read_error_other_than_a_deleted_record_is_raised():
    ids = ["b", "a"]

    def load(record_id):
        raise OSError("storage away")
    with pytest.raises(OSError, match="storage away"):
        page(ids, load, 10, None)
