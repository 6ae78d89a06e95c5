"""Lossless-recording logic of the rig (no ROS): publish counters, duplicate filter, a bounded record
queue drained by a writer thread, and the published-vs-recorded accounting.

The recorder node takes raw messages on its (high-priority) main thread and only appends them to a
:class:`RecordQueue`; a :class:`WriterThread` at a lower priority writes them to the bag in batches
and closes a chunk every ``flush_period_s``. When the queue is full (the writer cannot keep up for
longer than the queue lasts) a message is dropped and counted, never silently. Every rig node counts
what it publishes (:class:`PublishCounter`, reported in its ``/diagnostics`` status under
``published``), so that a run can state recorded == published per topic (:func:`message_accounting`).
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping


class PublishCounter:
    """Messages published per topic by one node (start-up re-sends are not counted: see
    :class:`DuplicateFilter`)."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}

    def count(self, topic: str, n: int = 1) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + n

    def encoded(self) -> str:
        """JSON object {topic: count} (the ``published`` value of a node's diagnostics status)."""
        return json.dumps(self.counts, sort_keys=True)


def decode_published(text: str | None) -> dict[str, int]:
    """The ``published`` diagnostics value -> {topic: count} (empty for a missing or bad value)."""
    if not text:
        return {}
    try:
        data = json.loads(text)
    except ValueError:
        return {}
    if not isinstance(data, dict):
        return {}
    return {str(k): int(v) for k, v in data.items() if isinstance(v, int) and not isinstance(v, bool)}


class DuplicateFilter:
    """Drops a message whose bytes equal the previous message on the same topic.

    The rig's start-up handshake re-sends the first sample of each data stream (stamp 0, identical
    bytes) until every subscriber has matched; these copies are not new samples and must not reach
    the bag (they are not counted as published either). Only the data topics are filtered (their
    messages carry a simulation-time stamp, so two different samples never have equal bytes).
    """

    def __init__(self, topics: Iterable[str]) -> None:
        self.topics = set(topics)
        self._last: dict[str, bytes] = {}
        self.dropped: dict[str, int] = {}

    def is_duplicate(self, topic: str, data: bytes) -> bool:
        if topic not in self.topics:
            return False
        if self._last.get(topic) == data:
            self.dropped[topic] = self.dropped.get(topic, 0) + 1
            return True
        self._last[topic] = bytes(data)
        return False


class RecordQueue:
    """Bounded FIFO between the take thread and the writer thread; a full queue drops and counts.

    ``deque.append`` / ``popleft`` are atomic in CPython, so :meth:`put` takes no lock (the take
    path stays a few hundred nanoseconds); the writer waits on an event set by :meth:`put` when it
    has gone idle.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity={capacity}: must be >= 1")
        self.capacity = int(capacity)
        self._items: deque = deque()
        self._wake = threading.Event()
        self.overflow: dict[str, int] = {}
        self.high_water = 0
        self.put_count = 0
        self.received: dict[str, int] = {}  # per topic, every message offered (queued or dropped)

    def __len__(self) -> int:
        return len(self._items)

    def put(self, topic: str, data: bytes, stamp_ns: int) -> bool:
        """Queue one message; False (and counted in ``overflow``) if the queue is full."""
        n = len(self._items)
        self.received[topic] = self.received.get(topic, 0) + 1
        if n >= self.capacity:
            self.overflow[topic] = self.overflow.get(topic, 0) + 1
            return False
        self._items.append((topic, data, stamp_ns))
        self.put_count += 1
        if n + 1 > self.high_water:
            self.high_water = n + 1
        if n == 0:
            self._wake.set()
        return True

    def take_batch(self, max_items: int, timeout_s: float) -> list[tuple[str, bytes, int]]:
        """Up to ``max_items`` queued messages, oldest first; waits up to ``timeout_s`` if empty."""
        if not self._items:
            self._wake.clear()
            if not self._items:
                self._wake.wait(timeout_s)
        batch: list[tuple[str, bytes, int]] = []
        items = self._items
        while items and len(batch) < max_items:
            batch.append(items.popleft())
        return batch

    @property
    def dropped(self) -> int:
        return sum(self.overflow.values())


class WriterThread:
    """Drains a :class:`RecordQueue` into ``write(topic, data, stamp_ns)`` in batches, calls
    ``flush()`` every ``flush_period_s`` (and after the last batch), at normal scheduling priority.

    Parameters
    ----------
    queue : RecordQueue
    write, flush : callables of the bag writer (only this thread calls them while it runs)
    flush_period_s : float
    batch : int
        Messages written per wake-up at most (the queue is re-checked between batches).
    on_start : callable or None
        Run first on the thread (the recorder drops the thread back to normal scheduling there).
    """

    def __init__(self, queue: RecordQueue, write: Callable[[str, bytes, int], None], flush: Callable[[], None],
                 flush_period_s: float = 0.5, batch: int = 2000, on_start: Callable[[], None] | None = None):
        self.queue = queue
        self._write, self._flush = write, flush
        self.flush_period_s = float(flush_period_s)
        self.batch = int(batch)
        self._on_start = on_start
        self._stop = threading.Event()
        self.written = 0
        self.batches = 0
        self.max_batch = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        try:
            if self._on_start is not None:
                self._on_start()
            next_flush = time.monotonic() + self.flush_period_s
            while True:
                stopping = self._stop.is_set()
                items = self.queue.take_batch(self.batch, 0.02)
                for topic, data, stamp_ns in items:
                    self._write(topic, data, stamp_ns)
                    self.written += 1
                if items:
                    self.batches += 1
                    self.max_batch = max(self.max_batch, len(items))
                now = time.monotonic()
                if now >= next_flush:
                    next_flush = now + self.flush_period_s
                    self._flush()
                if stopping and not len(self.queue):
                    break
            self._flush()
        except BaseException as exc:  # noqa: BLE001 - reported by stop(); the take thread carries on
            self.error = exc

    def stop(self, timeout_s: float = 30.0) -> None:
        """Write everything queued so far, flush, and end the thread."""
        self._stop.set()
        self._thread.join(timeout_s)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()


def message_accounting(published: Mapping[str, int | None], recorded: Mapping[str, int],
                       topics: Iterable[str] | None = None,
                       received: Mapping[str, int] | None = None) -> tuple[dict[str, dict], int]:
    """Per-topic ``{"published", "recorded"}`` and the total number of lost messages.

    ``published`` is None for a topic whose publishers do not report counts (a user's command
    topic): it is listed, and its loss is what the recorder ``received`` (took from DDS) but did not
    write (a queue overflow, a failed writer), so that no loss is silent. A topic recorded more often
    than published (should not happen) counts as zero loss, not a negative one.
    """
    received = received or {}
    names = sorted(set(topics) if topics is not None else set(published) | set(recorded))
    table, lost = {}, 0
    for name in names:
        p = published.get(name)
        r = int(recorded.get(name, 0))
        table[name] = {"published": p, "recorded": r}
        if p is not None:
            lost += max(0, int(p) - r)
        else:
            lost += max(0, int(received.get(name, 0)) - r)
    return table, lost


def merge_published(per_node: Iterable[Mapping[str, int]]) -> dict[str, int]:
    """Sum the published counts of several nodes (``/diagnostics`` is published by every node)."""
    total: dict[str, int] = {}
    for counts in per_node:
        for topic, n in counts.items():
            total[topic] = total.get(topic, 0) + int(n)
    return total
