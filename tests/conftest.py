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
