"""The local executor's worker pool (``splatsearch.executors.spawn_pool``) and Ctrl-C."""

from __future__ import annotations

import pytest


def test_a_ctrl_c_while_the_pool_starts_reaches_the_main_process(monkeypatch):
    """The pool's workers start with Ctrl-C ignored; one that comes meanwhile must not be dropped (CI saw a
    harvest run to its end through a Ctrl-C sent as its pool started)."""
    import multiprocessing as mp
    import os
    import signal
    import time

    from splatsearch.executors import spawn_pool

    ctx = mp.get_context("spawn")
    start = ctx.Pool

    def pool_hit_by_ctrl_c(processes):
        os.kill(os.getpid(), signal.SIGINT)
        return start(processes)

    monkeypatch.setattr(ctx, "Pool", pool_hit_by_ctrl_c)
    monkeypatch.setattr(mp, "get_context", lambda kind: ctx)
    pool = None
    with pytest.raises(KeyboardInterrupt):
        pool = spawn_pool(1)
        time.sleep(1.0)
    if pool is not None:
        pool.terminate()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
