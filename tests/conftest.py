"""Test session settings: torch runs on one thread, as the CLI does by default (see
``splatsearch --torch-threads``)."""

import signal

import pytest

from splatsearch.cli import set_torch_threads

set_torch_threads(1)


@pytest.fixture
def ctrl_c_raises():
    """SIGINT raises KeyboardInterrupt here, and in the processes this one starts, for the test's length. A
    shell starts a background job (``cmd &``) with SIGINT ignored, and Python then leaves it ignored, in pytest
    and in every child: the Ctrl-C tests failed so when CI was launched in the background."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.fixture(scope="session")
def frames_dir(tmp_path_factory):
    """Labelled frames (``datagen frames``) of train homes 0 and 1, 6 a home, one shard each."""
    from datagen.frames import FramesConfig, harvest_frames_home

    out = tmp_path_factory.mktemp("frames")
    for i in range(2):
        harvest_frames_home((f"embedded/train/{i}", str(out), FramesConfig(per_home=6), 0, i))
    return out
