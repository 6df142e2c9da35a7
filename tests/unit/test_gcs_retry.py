"""gcs_scripts.common.retry_on_timeout: a command MAVSDK reports as TIMEOUT is sent again; other failures are not."""
import asyncio
from types import SimpleNamespace

import pytest

from gcs_scripts.common import retry_on_timeout


class FakeError(Exception):
    def __init__(self, name):
        super().__init__(name)
        self.result = SimpleNamespace(name=name)


def _command(failures):
    """An async command that raises the given results, one per call, then succeeds."""
    calls = []

    async def land():
        calls.append(1)
        if len(calls) <= len(failures):
            raise FakeError(failures[len(calls) - 1])
        return "ok"
    return land, calls


def test_two_timeouts_then_the_answer():
    land, calls = _command(["TIMEOUT", "TIMEOUT"])
    said = []
    assert asyncio.run(retry_on_timeout(land, say=said.append)) == "ok"
    assert len(calls) == 3
    assert said == ["land(): no answer (MAVSDK TIMEOUT), sending again (2/3)",
                    "land(): no answer (MAVSDK TIMEOUT), sending again (3/3)"]


def test_the_last_timeout_is_raised():
    land, calls = _command(["TIMEOUT"] * 3)
    with pytest.raises(FakeError, match="TIMEOUT"):
        asyncio.run(retry_on_timeout(land))
    assert len(calls) == 3


def test_a_denial_is_not_repeated():
    arm, calls = _command(["COMMAND_DENIED"])
    with pytest.raises(FakeError, match="COMMAND_DENIED"):
        asyncio.run(retry_on_timeout(arm, tries=3))
    assert len(calls) == 1
