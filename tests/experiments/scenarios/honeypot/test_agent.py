"""The honeypot decoy agent: decoys acting together decide as each would alone."""

from __future__ import annotations

import random

import numpy as np

from agents.protocol import Call, Decision, Heard, act_together
from agents.seeding import run_seeds
from comms.payload import Payload, same
from experiments.scenarios.honeypot.agent import HoneypotDecoy, _team_states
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


def _known_alone(d: HoneypotDecoy, call: Call) -> list[np.ndarray]:
    """What decoy ``d`` knows of the team, built field by field for it alone (the
    reference the batch is checked against)."""
    fields = [f.copy() for f in d._initial]
    for j, heard in call.peers.items():
        data = heard.data
        row = [data["ft"], data["attacker"], data["heading"], data["gamma"], data["los"]]
        if heard.age > 0 and d.learner.peer_estimate == "dead_reckoning":
            row[0], row[1] = d._estimate(j, heard)
        for f, v in zip(fields, row, strict=True):
            f[j] = v
    i = int(d._me[0])
    for f, name in zip(fields, ("ft", "attacker", "heading", "gamma", "los"), strict=True):
        f[i] = call.obs[name]
    return fields


def test_team_states_are_each_decoys_own_view() -> None:
    """The batch of several decoys' views equals each built alone, bit for bit: peers
    heard by some and not others, other shares, old shares dead-reckoned or not, each
    decoy hearing most peers (a dense topology) or a few (a sparse one)."""
    rng = random.Random(0)
    for trial in range(80):
        n, estimate = rng.choice([2, 4, 7, 16, 40]), rng.choice(["last", "dead_reckoning"])
        heard_p = rng.choice([0.8, 0.15])
        params, learner = WorldParams(n_agents=n), LearnerParams(peer_estimate=estimate)
        world = HoneypotWorld(params)
        world.reset(trial)
        for _ in range(rng.randint(0, 20)):
            world.step([{"heading": rng.randrange(params.n_headings)} for _ in range(n)])
        hosted = rng.sample(range(n), rng.randint(1, n))
        decoys = [HoneypotDecoy(params, learner, i) for i in hosted]
        obs = [world.observe(i) for i in range(n)]
        shares = [decoys[0].share(0, o) for o in obs]
        others = shares[1:] + shares[:1]
        calls = [Call(5, obs[i], {
            j: Heard(shares[j] if rng.random() < 0.8 else others[j], 0, rng.choice([0, 0, 2]))
            for j in range(n) if j != i and rng.random() < heard_p}) for i in hosted]
        team = _team_states(decoys, calls)
        for k, (d, call) in enumerate(zip(decoys, calls, strict=True)):
            alone = _known_alone(d, call)
            for name, f in zip(("ft", "attacker", "ft_heading", "gamma", "los"), alone,
                               strict=True):
                got = getattr(team, name)[k]
                assert got.dtype == f.dtype and got.tobytes() == f.tobytes(), (trial, name)
