"""The event-loop choice: named by one variable, checked before any child starts."""

from __future__ import annotations

import asyncio

import pytest

from comms import loop


async def _loop_type() -> str:
    return type(asyncio.get_running_loop()).__module__


def test_uvloop_is_the_default_but_where_real_time_is_paced(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(loop.ENV, raising=False)
    default = loop.available()[-1]
    assert loop.chosen() == default
    assert loop.run(_loop_type()).startswith(default)
    assert loop.chosen(paces_real_time=True) == "asyncio"


def test_the_variable_names_every_process_s_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(loop.ENV, "asyncio")
    assert loop.chosen() == "asyncio" == loop.chosen(paces_real_time=True)
    assert loop.run(_loop_type()).startswith("asyncio")


def test_uvloop_runs_when_chosen(monkeypatch: pytest.MonkeyPatch) -> None:
    if "uvloop" not in loop.available():
        pytest.skip("uvloop is not installed")
    monkeypatch.setenv(loop.ENV, "uvloop")
    assert loop.run(_loop_type()).startswith("uvloop")
    assert loop.run(_loop_type(), loop="asyncio").startswith("asyncio")


def test_an_unknown_loop_is_named_in_the_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(loop.ENV, "trio")
    with pytest.raises(ValueError, match=r"DECOYNET_EVENT_LOOP='trio'.*asyncio, uvloop"):
        loop.chosen()
