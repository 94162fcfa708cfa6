"""Test session settings: torch runs on one thread, as the CLI does by default (see
``splatsearch --torch-threads``)."""

from splatsearch.cli import set_torch_threads

set_torch_threads(1)
