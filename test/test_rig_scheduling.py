"""Real-time scheduling and bounded exit of the rig's processes (no ROS): the policy's levels, the
start-up watch's verdicts, a kernel-bounded exit of a process whose interpreter is stuck, demotion of
another process's real-time threads, and why the rig uses SCHED_RR (a spin-wait at real-time priority
for a thread of the same priority on the same CPU ends within a time slice instead of never)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from vscl_rig.rig.core import scheduling
from vscl_rig.rig.core.startup import StartupWatch


def _real_time_permitted() -> bool:
    from vscl_rig.rig.launcher import real_time_permitted

    return real_time_permitted()


needs_real_time = pytest.mark.skipif(not sys.platform.startswith("linux") or not _real_time_permitted(),
                                     reason="real-time scheduling is not permitted on this host")


def test_thread_levels_put_the_loop_above_the_middleware_and_never_below_one():
    assert scheduling.thread_levels([11, 12, 13], 12, 20) == {11: 19, 12: 20, 13: 19}
    assert scheduling.thread_levels([11, 12], 11, 1) == {11: 1, 12: 1}
    assert scheduling.thread_levels([11, 12], 11, 0) == {}
    assert scheduling.REAL_TIME_POLICY == os.SCHED_RR


def test_startup_watch_waits_until_the_bound_then_says_what_the_nodes_waited_for():
    watch = StartupWatch(("plant", "sensor", "controller", "tunnel"), timeout_s=60.0, start_s=100.0)
    waiting: dict[str, dict] = {"plant": {"steps": 0, "waiting_for": "airspeed"}, "tunnel": {"samples": 0}}
    assert watch.failure(159.9, waiting) is None  # inside the bound
    message = watch.failure(160.5, waiting)
    assert message is not None, "no failure past the bound"
    print("\n" + message)
    assert message.startswith("the rig did not start within 60 s")
    assert "plant: waiting for airspeed" in message
    assert "sensor: no status" in message and "controller: no status" in message
    assert "tunnel" not in message  # it reported and waits for nothing it can say


def test_startup_watch_is_done_at_the_first_step():
    watch = StartupWatch(("plant",), timeout_s=5.0, start_s=0.0)
    assert watch.failure(1.0, {"plant": {"steps": 3}}) is None
    assert watch.started
    assert watch.failure(1e6, {}) is None  # a started rig is never a failed start, however late
    with pytest.raises(ValueError, match="timeout_s"):
        StartupWatch(("plant",), timeout_s=0.0, start_s=0.0)


def test_startup_watch_without_any_status_names_the_plant():
    watch = StartupWatch((), timeout_s=1.0, start_s=0.0)
    message = watch.failure(2.0, {"plant": {"steps": 0}})
    assert message is not None and message.endswith("plant: no step yet")


def test_exit_alarm_ends_a_process_whose_interpreter_is_stuck():
    """A call that never returns and holds the interpreter lock (as a middleware call stuck in its
    teardown can): a Python watchdog thread never runs, the kernel's SIGALRM ends the process."""
    code = textwrap.dedent("""
        import ctypes, os, threading, time
        from vscl_rig.rig.core.scheduling import arm_exit_alarm
        def watchdog():
            time.sleep(0.2)
            print("watchdog ran", flush=True)
            os._exit(0)
        threading.Thread(target=watchdog, daemon=True).start()
        arm_exit_alarm(1.0)
        ctypes.PyDLL(None).pause()  # blocks for ever without releasing the interpreter lock
    """)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    elapsed = time.monotonic() - t0
    print(f"\nended by {proc.returncode} after {elapsed:.2f} s (bound 1 s + interpreter start)")
    assert proc.returncode == -signal.SIGALRM, proc.stderr
    assert "watchdog ran" not in proc.stdout  # the thread could not run: the alarm is what ended it
    assert elapsed < 30.0


@needs_real_time
def test_demote_process_takes_every_thread_of_another_process_off_real_time():
    code = textwrap.dedent("""
        import os, sys, threading, time
        from vscl_rig.rig.core import scheduling
        threading.Thread(target=time.sleep, args=(60,), daemon=True).start()
        tids = scheduling.process_threads()
        assert scheduling.set_real_time(tids, scheduling.thread_levels(tids, threading.get_native_id(), 5)) is None
        print(len(tids), flush=True)
        sys.stdin.read()
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None  # stdout=PIPE
        n_threads = int(proc.stdout.readline())
        rt = scheduling.real_time_threads(proc.pid)
        assert len(rt) == n_threads >= 2
        assert {os.sched_getparam(t).sched_priority for t in rt} == {4, 5}
        assert scheduling.demote_process(proc.pid) == n_threads
        assert scheduling.real_time_threads(proc.pid) == []
        assert all(os.sched_getscheduler(t) == os.SCHED_OTHER for t in scheduling.process_threads(proc.pid))
    finally:
        proc.kill()
        proc.wait()
    assert scheduling.demote_process(proc.pid) == 0  # gone: nothing to do, no error


_SPIN_WAIT = textwrap.dedent("""
    # A waits, spinning, for B: B is asleep until A wakes it, both pinned to one CPU at the same
    # real-time priority (as two threads of a pinned node); A gives up after 2 s (the test's bound)
    import mmap, os, sys, time
    policy, cpu = int(sys.argv[1]), int(sys.argv[2])
    flag = mmap.mmap(-1, 1)
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.sched_setaffinity(0, {cpu}); os.sched_setscheduler(0, policy, os.sched_param(10))
        os.read(r, 1)
        flag[0] = 1
        os._exit(0)
    os.sched_setaffinity(0, {cpu}); os.sched_setscheduler(0, policy, os.sched_param(10))
    time.sleep(0.2)
    t0 = time.perf_counter()
    os.write(w, b"x")
    while flag[0] == 0 and time.perf_counter() - t0 < 2.0:
        pass
    waited = time.perf_counter() - t0
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    os.waitpid(pid, 0)
    print(flag[0], waited)
""")


@needs_real_time
def test_a_spin_wait_at_the_rigs_policy_ends_within_a_time_slice():
    """Fast DDS's asynchronous writer busy-waits for other threads of its participant. Under the rig's
    SCHED_RR the thread it waits for runs after one time slice (100 ms by default) of the spinning one;
    under SCHED_FIFO it would never run (measured with this script: flag not set after 2 s, every time)."""
    cpu = min(os.sched_getaffinity(0))
    proc = subprocess.run([sys.executable, "-c", _SPIN_WAIT, str(scheduling.REAL_TIME_POLICY), str(cpu)],
                          capture_output=True, text=True, timeout=60)
    flag, waited = proc.stdout.split()
    slice_ms = int(open("/proc/sys/kernel/sched_rr_timeslice_ms").read())
    print(f"\nSCHED_RR (slice {slice_ms} ms): the waited-for process ran after {float(waited) * 1e3:.0f} ms "
          "of spinning")
    assert flag == "1", proc.stderr
    assert float(waited) < 2.0


def test_a_process_is_named_by_pid_and_start_time_so_a_reused_pid_is_not_it():
    """``process_alive(pid, started)`` is true for the process that had ``started`` and false once it has
    exited (also when only its pid would still match: a later start time stands for a reused pid)."""
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        started = scheduling.start_ticks(proc.pid)
        assert started is not None and started > 0
        assert scheduling.process_alive(proc.pid) and scheduling.process_alive(proc.pid, started)
        assert not scheduling.process_alive(proc.pid, started + 1)  # same pid, another start: not this process
    finally:
        proc.kill()
        proc.wait()
    assert scheduling.start_ticks(proc.pid) is None or scheduling.start_ticks(proc.pid) != started
    assert not scheduling.process_alive(proc.pid, started)
