"""The local executor's worker pool (``splatsearch.executors.spawn_pool``) and Ctrl-C."""

from __future__ import annotations

import pytest


def _pool_hit_by_ctrl_c(monkeypatch):
    """``multiprocessing``'s spawn context, patched so that starting a Pool sends this process a SIGINT first."""
    import multiprocessing as mp
    import os
    import signal

    ctx = mp.get_context("spawn")
    start = ctx.Pool

    def pool_hit_by_ctrl_c(processes):
        os.kill(os.getpid(), signal.SIGINT)
        return start(processes)

    monkeypatch.setattr(ctx, "Pool", pool_hit_by_ctrl_c)
    monkeypatch.setattr(mp, "get_context", lambda kind: ctx)


def test_a_ctrl_c_while_the_pool_starts_reaches_the_main_process(monkeypatch, ctrl_c_raises):
    """The pool's workers start with Ctrl-C ignored; one that comes meanwhile must not be dropped (CI saw a
    harvest run to its end through a Ctrl-C sent as its pool started)."""
    import signal

    from splatsearch.executors import spawn_pool

    _pool_hit_by_ctrl_c(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        spawn_pool(1)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())


def test_a_ctrl_c_taken_by_another_thread_waits_till_the_pool_is_up(monkeypatch, capfd, ctrl_c_raises):
    """With SIGINT blocked in the main thread, the kernel hands a Ctrl-C to another thread (here a waiting
    one, as tqdm's monitor or torch's workers are); its KeyboardInterrupt then broke the pool's start half-way,
    and each worker died on its half-sent start-up with a traceback (EOFError). Now it is raised once the
    pool is up, and stopped, and the workers say nothing."""
    import threading
    import time

    from splatsearch.executors import spawn_pool

    done = threading.Event()
    waiter = threading.Thread(target=done.wait, daemon=True)
    waiter.start()
    _pool_hit_by_ctrl_c(monkeypatch)
    try:
        with pytest.raises(KeyboardInterrupt):
            spawn_pool(1)
    finally:
        done.set()
    time.sleep(3.0)  # a worker that was cut off would have printed by now
    assert "Traceback" not in capfd.readouterr().err


def test_a_ctrl_c_while_the_pool_starts_is_ignored_where_it_was_ignored(monkeypatch):
    import signal

    from splatsearch.executors import spawn_pool

    _pool_hit_by_ctrl_c(monkeypatch)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with spawn_pool(1) as pool:
            assert pool.apply(abs, (-3,)) == 3  # still up
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)
