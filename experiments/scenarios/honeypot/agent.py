"""The honeypot decoy as an :class:`~agents.protocol.Agent`: Algorithm 1 of the paper
(:mod:`experiments.scenarios.honeypot.decoy`) for one decoy, on the team state it knows.

At each tick the decoy rebuilds the team state from what it senses (its FT and attacker,
the HVA, the honeypot) and from its peers' freshest shares (as heard, or dead-reckoned
along their last heading when ``peer_estimate = "dead_reckoning"``), learns from the step
just taken, and samples its next heading. It shares its FT and attacker, and forecasts
them one tick ahead: the FT moves as it steers it and the attacker answers by PN, exactly
as its look-ahead computed (bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from agents.protocol import Call, Decision, Heard
from agents.seeding import agent_draws
from comms.payload import Payload
from experiments.scenarios.honeypot import decoy
from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world import decoy_position, schema
from experiments.scenarios.honeypot.world_params import WorldParams

if TYPE_CHECKING:
    from experiments.scenarios.honeypot import learner_kernels as compiled
else:
    compiled = None  # the compiled learner, loaded with the first decoy


def _load_compiled() -> ModuleType:
    """:mod:`learner_kernels`, imported on the first call (it loads numba)."""
    global compiled
    if compiled is None:
        from experiments.scenarios.honeypot import learner_kernels as learner

        compiled = learner
    return compiled


class HoneypotDecoy:
    """Decoy ``agent`` of a team of ``n_agents``.

    Its learner is :mod:`learner_kernels`, imported when a decoy is made: a process that
    never learns (the launcher) does not load numba (0.4 s, about 120 MiB).
    """

    def __init__(self, world: WorldParams, learner: LearnerParams, agent: int) -> None:
        self.world, self.learner = world, learner
        self.schema = schema(world)
        self._me = np.array([agent], dtype=np.int64)
        init = dyn.initial(world, batch=1)
        self._initial = _Known(init.ft[0], init.attacker[0], init.ft_heading[0],
                               init.gamma[0], init.los[0])
        self._memory: decoy.DecoyMemory | None = None
        self._saved: Payload | None = None
        self._uniforms = np.zeros(1)
        self._noise = np.zeros(world.n_headings)
        self._last_tick = -1
        _load_compiled().warm_up(learner, world)

    def start(self, seed: np.random.SeedSequence) -> None:
        """Draw the episode's initial-policy noise and per-tick uniforms; forget regrets."""
        draws = agent_draws(seed, self.world.n_headings, self.world.max_ticks)
        self._uniforms, self._noise = draws.uniforms, draws.initial_noise
        self._memory, self._saved, self._last_tick = None, None, -1

    def share(self, tick: int, obs: Payload) -> Payload:
        """Its FT and attacker as sensed, and where the decoy itself is."""
        own = {k: obs[k] for k in ("ft", "heading", "attacker", "gamma", "los")}
        return {**own, "position": decoy_position(obs["ft"], obs["attacker"],
                                                  self.world.decoy_offset_m)}

    def act(self, tick: int, obs: Payload, peers: Mapping[int, Heard]) -> Decision:
        """Learn from the last step (Algorithm 1 steps 4–7), then sample a heading."""
        return self.act_together([self], [Call(tick, obs, peers)])[0]

    @classmethod
    def act_together(cls, decoys: Sequence[HoneypotDecoy], calls: Sequence[Call]
                     ) -> list[Decision]:
        """The acts of several decoys of one run (those of one process), their learning
        steps in one call of the compiled learner; each acts as it would alone."""
        team = _team_states(decoys, calls)
        steps = [d._from(call.tick, team, k)
                 for k, (d, call) in enumerate(zip(decoys, calls, strict=True))]
        memories = [memory for memory, _ in steps]
        learning = [k for k, (_, learns) in enumerate(steps) if learns]
        reports: list[Payload] = [{} for _ in decoys]
        if learning:
            first = decoys[learning[0]]
            known = team if len(learning) == len(decoys) else team.rows(learning)
            # What each played: its FT's heading as it senses it (its own in ``known``).
            played = np.array([calls[k].obs["heading"] for k in learning], dtype=np.int64)
            learned = compiled.learn_each(first.learner, first.world,
                                          [memories[k] for k in learning], played, known)
            for k, (memory, info) in zip(learning, learned, strict=True):
                memories[k] = memory
                reports[k] = {"reward": info.reward.item(),
                              "max_avg_regret": info.max_avg_regret.item(),
                              "fallback": info.fallback.item()}
        uniforms = np.array([d._uniforms[min(call.tick, d._uniforms.size - 1)]
                             for d, call in zip(decoys, calls, strict=True)])
        headings = compiled.choose_each(memories, uniforms).tolist()
        return [d._decide(memory, heading, report)
                for d, memory, heading, report in zip(decoys, memories, headings, reports,
                                                      strict=True)]

    def _from(self, tick: int, team: dyn.WorldState, row: int
              ) -> tuple[decoy.DecoyMemory, bool]:
        """The memory this tick starts from, and whether it has the last step to learn
        (not at the episode's first tick, a join mid-episode or after skipped ticks, where
        it begins anew or resumes from the team as it knows it, ``team``'s ``row``)."""
        gap = tick != self._last_tick + 1
        self._last_tick = tick
        if tick > 0 and self._memory is not None and not gap:
            return self._memory, True
        lp, w, me, state = self.learner, self.world, self._me, team.rows([row])
        if tick == 0:
            return compiled.start(lp, w, state, me, self._noise[None, None, :]), False
        if self._memory is None:  # joining mid-episode: from a checkpoint, or anew
            return self._resume(state) or compiled.start(
                lp, w, state, me, self._noise[None, None, :]), False
        m = self._memory  # ticks were skipped: keep the regrets, look ahead from here
        return compiled.resume(lp, w, state, me, m.regret, m.count, m.t), False

    def _decide(self, memory: decoy.DecoyMemory, heading: int, report: Payload) -> Decision:
        """Keep ``memory``; ``heading`` was sampled from its policy (Algorithm 1 step 3)."""
        self._memory = memory
        return Decision({"heading": heading}, report, self._forecast(memory, heading))

    def save(self) -> Payload:
        """The regrets, their counts and the update count (empty before the first act)."""
        m = self._memory
        return {} if m is None else {"t": m.t, "regret": m.regret, "count": m.count}

    def load(self, saved: Payload) -> None:
        """Resume from ``saved`` at the next :meth:`act`."""
        self._saved = saved

    def _resume(self, state: dyn.WorldState) -> decoy.DecoyMemory | None:
        saved, self._saved = self._saved, None
        if not saved:
            return None
        return compiled.resume(self.learner, self.world, state, self._me, saved["regret"],
                            saved["count"], int(saved["t"]))

    def _heard_row(self, j: int, heard: Heard) -> tuple[object, ...]:
        """Peer ``j``'s FT, attacker, FT heading, attacker heading and line of sight as
        this decoy knows them from ``heard`` (dead-reckoned when it is old)."""
        d = heard.data
        ft, att = d["ft"], d["attacker"]
        if heard.age > 0 and self.learner.peer_estimate == "dead_reckoning":
            ft, att = self._estimate(j, heard)
        return ft, att, d["heading"], d["gamma"], d["los"]

    def _estimate(self, j: int, heard: Heard) -> tuple[np.ndarray, np.ndarray]:
        """A peer's FT and attacker ``age`` ticks after it shared them, extrapolated
        along its last heading and speed (dead reckoning)."""
        d = heard.data
        ft = d["ft"] + heard.age * dyn.ft_steps(self.world)[j, d["heading"]]
        v = self.world.dt_s * self.world.attacker_speed_mps
        att = d["attacker"] + heard.age * v * np.array([math.cos(d["gamma"]),
                                                        math.sin(d["gamma"])])
        return ft, att

    def _forecast(self, memory: decoy.DecoyMemory, heading: int) -> Payload | None:
        """This decoy's share one tick ahead, if the world applies ``heading`` (None when
        it senses with noise: what it will sense is not known ahead)."""
        if self.world.noisy_sensing:
            return None
        look = memory.lookahead
        ft, att = look.ft[0, 0, heading], look.attacker[0, 0, heading]
        return {"ft": ft, "heading": heading, "attacker": att,
                "gamma": float(look.gamma[0, 0, heading]),
                "los": float(look.los[0, 0, heading]),
                "position": decoy_position(ft, att, self.world.decoy_offset_m)}


#: What a decoy senses of itself, in the order of :class:`_Known`'s fields.
_SENSED = ("ft", "attacker", "heading", "gamma", "los")


class _Known(NamedTuple):
    """Each agent's FT, attacker, FT heading, attacker heading and line of sight, as one
    decoy knows them: arrays indexed by agent (``(N, 2)`` or ``(N,)``)."""

    ft: np.ndarray
    attacker: np.ndarray
    heading: np.ndarray
    gamma: np.ndarray
    los: np.ndarray


def _known_rows(init: Sequence[np.ndarray], read: Sequence[np.ndarray], calls: Sequence[Call],
                common: list[int], own: list[int]) -> list[np.ndarray]:
    """Each field of the team, a row per call (of agent ``own[k]``): each peer of
    ``common`` as ``read`` where the call heard it, else as at ``init`` (its own agent's
    cells are the caller's). Where every call heard every peer read but itself (the
    complete graph, a decoy alone) the rows are ``read``; else the larger part is copied
    whole and the rest cut in, all in one go: a sparse topology's row is mostly at the
    initial state (6 of 256 peers heard), a dense one's mostly as read."""
    rows, heard, known = len(calls), [len(call.peers) for call in calls], set(common)
    if all(len(common) == n + (i in known) for n, i in zip(heard, own, strict=True)):
        return [field[None] if rows == 1 else np.repeat(field[None], rows, axis=0)
                for field in read]
    if 2 * sum(heard) <= rows * len(common):
        ks = np.repeat(np.arange(rows), heard)
        js = np.fromiter((j for call in calls for j in call.peers), dtype=np.intp,
                         count=ks.size)
        whole, cut_in = init, read
    else:
        unheard = np.zeros((rows, init[0].shape[0]), dtype=bool)
        unheard[:, common] = True
        for k, call in enumerate(calls):
            unheard[k, list(call.peers)] = False
        ks, js = np.nonzero(unheard)
        whole, cut_in = read, init
    team = [np.repeat(field[None], rows, axis=0) for field in whole]
    for field, value in zip(team, cut_in, strict=True):
        field[ks, js] = value[js]
    return team


def _team_states(decoys: Sequence[HoneypotDecoy], calls: Sequence[Call]) -> dyn.WorldState:
    """The team as each decoy knows it, decoy k's in row k of one batch (the rows the
    compiled learner takes at once): itself as sensed, each peer as last heard (or
    dead-reckoned), a peer never heard at its initial state. The decoys of one process
    mostly hold the same shares (one message handed to each): a share is read once for
    all that hold it (:func:`_known_rows`), and only what a decoy knows otherwise is written in
    its own row element by element."""
    first = decoys[0]
    init = first._initial
    common: dict[int, Heard] = {}
    for call in calls:
        for j, heard in call.peers.items():
            common.setdefault(j, heard)
    base = [field.copy() for field in init]
    for j, heard in common.items():
        for field, value in zip(base, first._heard_row(j, heard), strict=True):
            field[j] = value
    own = [int(d._me[0]) for d in decoys]
    if len(calls) == 1:  # a decoy alone: its row is what it heard, and itself as sensed
        for field, name in zip(base, _SENSED, strict=True):
            field[own[0]] = calls[0].obs[name]
        return _state(calls, [field[None] for field in base])
    team = _known_rows(init, base, calls, list(common), own)
    for k, (d, call) in enumerate(zip(decoys, calls, strict=True)):
        for j, mine in call.peers.items():
            heard = common[j]  # mostly the very same (one board's, see agents.board)
            if mine is not heard and (mine.data is not heard.data or mine.age != heard.age):
                for field, value in zip(team, d._heard_row(j, mine), strict=True):
                    field[k, j] = value
    for k, (i, call) in enumerate(zip(own, calls, strict=True)):
        for field, name in zip(team, _SENSED, strict=True):
            field[k, i] = call.obs[name]
    return _state(calls, team)


def _state(calls: Sequence[Call], team: Sequence[np.ndarray]) -> dyn.WorldState:
    """The batch of the team states ``team`` (:data:`_SENSED`'s fields, a row per call),
    each with its call's HVA and honeypot."""
    ft, attacker, heading, gamma, los = team
    return dyn.WorldState(
        tick=calls[0].tick, ship=np.array([call.obs["ship"] for call in calls]),
        honeypot=np.array([call.obs["honeypot"] for call in calls]),
        ft=ft, ft_heading=heading, attacker=attacker, gamma=gamma, los=los)
