"""The live view of a run: a plug-in scenario found by its configured name, an ETA for any."""

from __future__ import annotations

import dataclasses
import re
import time

from comms.messages import EpisodeEnd, Info, Observation
from experiments.scenarios.null import SCENARIO as NULL
from experiments.watch import RunView

#: The null scenario with a status line, as a plug-in outside the built-in names.
STATUSED = dataclasses.replace(NULL, name="statused",
                               status=lambda obs: f"{len(obs)} agents sensed")
#: The same without the hook that says how long an episode is.
UNTIMED = dataclasses.replace(NULL, name="untimed", episode_ticks=None)


def _view(scenario: str) -> RunView:
    view = RunView("r1")
    view.take(Info(run="r1", scenario=scenario, schema_name="null", schema_version=1,
                   n_agents=4, episodes=2, seed=0, world={"ticks": 1000}, learner={}))
    return view


def _sensed(view: RunView, tick: int) -> None:
    view.take(Observation(schema_name="null", schema_version=1, episode=0, tick=tick,
                          agent=0, data={"x": 0.0}))


def test_a_plug_in_status_line_is_found_by_its_configured_name() -> None:
    view = _view("tests.experiments.test_watch:STATUSED")
    _sensed(view, 1)
    assert "1 agents sensed" in view.line()


def test_every_scenario_gets_an_eta() -> None:
    timed, untimed = _view("null"), _view("tests.experiments.test_watch:UNTIMED")
    for view in (timed, untimed):
        _sensed(view, 1)
        assert view.clock is not None
        view.clock = (time.monotonic() - 10.0, 1)  # ten seconds ago, at tick 1
        _sensed(view, 101)  # about 10 ticks/s since
    assert 85 <= _eta(timed) <= 90  # 1000 ticks an episode, as the scenario says
    assert "ETA" not in untimed.pace()
    untimed.take(EpisodeEnd(episode=0, ticks=500))  # as long as the episode before
    assert 35 <= _eta(untimed) <= 40


def _eta(view: RunView) -> int:
    found = re.search(r"ETA (\d+) s", view.pace())
    assert found is not None, view.pace()
    return int(found.group(1))
