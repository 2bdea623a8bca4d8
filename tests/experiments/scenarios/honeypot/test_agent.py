"""The honeypot decoy agent: decoys acting together decide as each would alone."""

from __future__ import annotations

from agents.protocol import Call, Decision, Heard, act_together
from agents.seeding import run_seeds
from comms.payload import Payload, same
from experiments.scenarios.honeypot.agent import HoneypotDecoy
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world import HoneypotWorld
from experiments.scenarios.honeypot.world_params import WorldParams


def _same(a: Decision, b: Decision) -> bool:
    return (a.action == b.action and a.report == b.report
            and (a.forecast is None) == (b.forecast is None)
            and (a.forecast is None or b.forecast is None or same(a.forecast, b.forecast)))


def test_decoys_acting_together_decide_as_each_alone() -> None:
    """A team acting alone and a twin team acting together, through a whole episode with
    a skipped tick for decoy 1 and decoy 2 joining late (a resume, beside learners)."""
    params, learner = WorldParams(), LearnerParams(rho=0.95)
    world = HoneypotWorld(params)
    world.reset(11)
    teams = [[HoneypotDecoy(params, learner, i) for i in range(4)] for _ in range(2)]
    for team in teams:
        for i, d in enumerate(team):
            d.start(run_seeds(11, 4).agents[i])
    sizes = set()
    while not world.done():
        tick = world.tick
        obs = [world.observe(i) for i in range(4)]
        shares = [d.share(tick, o) for d, o in zip(teams[0], obs, strict=True)]
        acting = [i for i in range(4) if not (i == 1 and tick == 40) and not (i == 2 and tick < 7)]
        calls = [Call(tick, obs[i], {j: Heard(s, tick, 0) for j, s in enumerate(shares)
                                     if j != i}) for i in acting]
        alone = [teams[0][i].act(*call) for i, call in zip(acting, calls, strict=True)]
        together = act_together([teams[1][i] for i in acting], calls)
        sizes.add(len(calls))
        assert all(_same(a, b) for a, b in zip(alone, together, strict=True)), tick
        actions: list[Payload | None] = [None] * 4
        for i, decision in zip(acting, alone, strict=True):
            actions[i] = decision.action
        world.step(actions)
    assert world.tick > 300 and sizes == {3, 4}
