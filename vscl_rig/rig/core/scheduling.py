"""Real-time scheduling of the rig's processes, and their bounded exit (Linux; no ROS).

Why SCHED_RR and not SCHED_FIFO. A thread under SCHED_FIFO keeps its CPU until it blocks or a thread
of a higher priority wants it; threads of the same priority never take turns. The rig's own threads
block by design (they wait for messages or deadlines), but the middleware's do not always: Fast DDS
2.14's asynchronous writer thread (``FlowControllerImpl::run``, the ``dds.asyn`` thread that sends
discovery data and repairs) busy-waits while another thread of its participant wants to remove a
sample and while a writer's mutex is taken (``try_lock`` in a loop). When the thread it waits for has
the same priority and the same CPU (every thread of a pinned node is pinned with it), that thread is
runnable but never runs: the asynchronous writer spins at real-time priority for ever. Its CPU is then
lost to every other thread of that priority (the other node pinned to it, its delivery threads) and,
but for the kernel's real-time throttling, to every ordinary process; a node that has to stop waits
in its teardown for the very thread that cannot run. SCHED_RR is SCHED_FIFO with a time slice
(``/proc/sys/kernel/sched_rr_timeslice_ms``, 100 ms by default) among threads of the same priority:
for threads that block within their slice, as the rig's do, it is the same; a thread that spins hands
its CPU to the others of its priority after one slice, so the wait ends.

On a stop the rig's processes give up real-time scheduling altogether (:func:`demote_process`): a
stopping process no longer needs it, and whatever it waits for in its teardown then shares the CPUs
with everything else, as does the supervisor that must be able to escalate to SIGKILL.

:func:`arm_exit_alarm` bounds the end of a process that stops by the kernel: SIGALRM with its default
action ends the process even when no Python code can run any more (a middleware call that never
returns while it holds the interpreter lock keeps a Python watchdog thread from running).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Collection
from pathlib import Path

#: the policy of every real-time thread of the rig (see the module docstring)
REAL_TIME_POLICY = getattr(os, "SCHED_RR", 2)
_REAL_TIME_POLICIES = {getattr(os, "SCHED_FIFO", 1), REAL_TIME_POLICY}


def thread_levels(tids: list[int], loop_tid: int, priority: int) -> dict[int, int]:
    """The real-time priority of each thread of a node: ``priority`` for its loop thread, one level
    below for every other thread (the middleware's), never below 1; empty when ``priority`` <= 0.

    A spinning middleware thread then cannot take the CPU from the node's loop (which must also be able
    to handle its stop signal); among themselves the middleware threads take turns (SCHED_RR).
    """
    if priority <= 0:
        return {}
    return {tid: priority if tid == loop_tid else max(1, priority - 1) for tid in tids}


def process_threads(pid: int | str = "self") -> list[int]:
    """The thread ids of process ``pid`` (empty when it is gone)."""
    try:
        return sorted(int(t) for t in os.listdir(f"/proc/{pid}/task"))
    except OSError:
        return []


def set_real_time(tids: list[int], levels: dict[int, int], cpus: Collection[int] | None = None) -> str | None:
    """Pin each thread of ``tids`` to ``cpus`` (None or empty: keep) and give those in ``levels`` their
    level under :data:`REAL_TIME_POLICY`.

    Returns None, or the first error (not permitted here) as text; a thread that ended meanwhile is skipped.
    """
    for tid in tids:
        try:
            if cpus:
                os.sched_setaffinity(tid, cpus)
            if levels.get(tid, 0) > 0:
                os.sched_setscheduler(tid, REAL_TIME_POLICY, os.sched_param(levels[tid]))
        except ProcessLookupError:
            continue
        except (OSError, AttributeError) as exc:
            return str(exc)
    return None


def real_time_threads(pid: int | str = "self") -> list[int]:
    """The threads of process ``pid`` that run under a real-time policy (SCHED_FIFO or SCHED_RR)."""
    out = []
    for tid in process_threads(pid):
        try:
            if os.sched_getscheduler(tid) in _REAL_TIME_POLICIES:
                out.append(tid)
        except OSError:
            continue
    return out


def demote_process(pid: int | str = "self") -> int:
    """Every real-time thread of process ``pid`` to normal scheduling (SCHED_OTHER, its nice value
    unchanged); return how many were demoted. Always permitted for one's own processes (lowering)."""
    demoted = 0
    for tid in real_time_threads(pid):
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            demoted += 1
        except OSError:
            continue
    return demoted


def arm_exit_alarm(seconds: float) -> None:
    """End this process by the kernel (SIGALRM, default action) ``seconds`` from now, unless it has
    ended by then. Replaces any earlier alarm; SIGALRM must not be used otherwise in the process."""
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    signal.setitimer(signal.ITIMER_REAL, max(float(seconds), 1e-3))


def descendants(pid: int) -> list[int]:
    """The process ids below ``pid`` (children, grandchildren, ...), from /proc."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def start_ticks(pid: int) -> int | None:
    """When process ``pid`` started (clock ticks after boot, field 22 of /proc/PID/stat), None when it
    does not exist: with the pid it names one process, also once the pid has been reused."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
    except (OSError, IndexError, ValueError):
        return None


def process_alive(pid: int, started: int | None = None) -> bool:
    """Whether process ``pid`` runs (a zombie, exited but not reaped, does not); with ``started`` (its
    :func:`start_ticks`), only if it is still that process and not a later one that got the same pid."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return fields[0] != "Z" and (started is None or int(fields[19]) == started)
    except (OSError, IndexError, ValueError):
        return False
