"""Fixtures of the transport tests: every transport kind as a parameter, and no Zenoh session
(or its watchdog thread) may outlive a test of this folder."""
import time

import pytest

from tests.protocol.transports.transport_kit import KINDS, PROCESS_KINDS, RUN_KINDS


@pytest.fixture(autouse=True)
def every_zenoh_session_is_closed():
    """No test may leave a Zenoh session (or its watchdog thread) behind."""
    yield
    from protocol.transports.zenoh.session import open_sessions
    deadline = time.monotonic() + 2.0
    while (left := open_sessions()) and time.monotonic() < deadline:
        time.sleep(0.02)  # a controller thread may still be closing after BYE
    assert not left, f"{len(left)} zenoh session(s) left open"


@pytest.fixture(params=KINDS)
def kind(request):
    return request.param


@pytest.fixture(params=RUN_KINDS)
def run_kind(request):
    return request.param


@pytest.fixture(params=PROCESS_KINDS)
def process_kind(request):
    return request.param
