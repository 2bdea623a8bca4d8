"""The key layout."""

from __future__ import annotations

import pytest

from comms.keys import Keys, check_run_id, key_matches


def test_layout_is_versioned_and_scoped_by_run() -> None:
    k = Keys("r1")
    assert k.state(3) == "decoynet/v1/r1/agent/3/state"
    assert k.action(0) == "decoynet/v1/r1/agent/0/action"
    assert k.obs(2) == "decoynet/v1/r1/world/obs/2"
    assert key_matches(k.states, k.state(7))
    assert not key_matches(Keys("r2").states, k.state(7))
    assert key_matches(k.everything, k.alive_agent(1))
    assert key_matches(k.world_all, k.obs(1))
    assert not key_matches(k.world_all, k.state(1))


@pytest.mark.parametrize(
    ("expr", "key", "ok"),
    [("a/*/c", "a/b/c", True), ("a/*/c", "a/b/b/c", False), ("a/**", "a", True),
     ("a/**/c", "a/x/y/c", True), ("a/**/c", "a/c", True), ("a/b", "a/b/c", False)],
)
def test_key_matching(expr: str, key: str, ok: bool) -> None:
    assert key_matches(expr, key) is ok


def test_agent_of() -> None:
    k = Keys("r")
    assert k.agent_of(k.state(12)) == 12
    assert k.agent_of(k.obs(3)) == 3
    assert k.agent_of(k.ready_agent(5)) == 5
    assert k.agent_of(k.info) is None
    assert k.agent_of("decoynet/v1/other/agent/1/state") is None


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "x" * 65, "a b"])
def test_bad_run_ids_are_refused(bad: str) -> None:
    with pytest.raises(ValueError, match="run id"):
        check_run_id(bad)
