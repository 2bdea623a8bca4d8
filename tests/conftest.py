"""Shared fixtures: free loopback ports and unique run ids for real Zenoh sessions."""

from __future__ import annotations

import secrets
import socket

import pytest

from comms.session import use_one_thread_runtime
from experiments.native import stale

if old := stale():  # the tests would run what the sources no longer say
    pytest.exit(f"compiled modules older than their sources: {', '.join(old)}; run "
                f"`make` (or python experiments/native.py) first", returncode=2)

# The test process runs Zenoh as decoynet's own processes do (their entry point sets it).
use_one_thread_runtime()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@pytest.fixture
def free_endpoint() -> str:
    """A ``tcp/127.0.0.1:<port>`` endpoint that was free a moment ago."""
    return f"tcp/127.0.0.1:{_free_port()}"


@pytest.fixture
def run_id() -> str:
    """A unique run id, so that concurrent tests never hear each other."""
    return "test-" + secrets.token_hex(4)
