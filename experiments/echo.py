"""Child processes of the messaging benchmarks, on the same callback-to-asyncio bridge as
the decoy processes.

``python -m experiments.echo rtt ENDPOINT PREFIX`` answers every payload on
``PREFIX/ping`` with the same payload on ``PREFIX/pong``, and exits on an empty payload.

``python -m experiments.echo tick ENDPOINT PREFIX I N MESSAGE_BYTES`` is decoy I of N in
a lock-step tick with no work in it, laid out as a run: a client of the world's router
at ENDPOINT, it answers each payload on ``PREFIX/obs/I`` with one message of
``MESSAGE_BYTES`` (its action and its share, as a decoy sends) on ``PREFIX/action/I``, to
which the world and every other decoy subscribe. On an empty observation it reports, on
``PREFIX/done/I``, the CPU seconds it used and the messages of the others it heard, then
exits. With ``bare`` after ``MESSAGE_BYTES`` it does a decoy's work instead
(:class:`BareDecoy`): the paper's tick bare, the science of a run with none of its runtime.
"""

from __future__ import annotations

import asyncio
import sys
from typing import Any

import msgpack

from agents.protocol import Heard
from agents.seeding import run_seeds
from comms import loop as event_loop
from comms.payload import Payload, from_wire, to_wire
from comms.session import SessionConfig
from comms.transport import process_cpu_s
from comms.zenoh_transport import ZenohTransport
from experiments.scenarios.honeypot.agent import HoneypotDecoy
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world import HoneypotWorld
from experiments.scenarios.honeypot.world_params import WorldParams


class BareWorld:
    """The paper world of a bare lock-step tick: what :class:`world.node.WorldNode` does
    with it, less the runtime. Observations go out as plain msgpack maps; the decoys'
    headings are read without validation; each tick's record is made and dropped (a run
    writes it to disk); the next episode begins when one ends."""

    def __init__(self, n_agents: int) -> None:
        self.world = HoneypotWorld(WorldParams(n_agents=n_agents))
        self.episode = 0
        self.world.reset(self.episode)

    def observations(self) -> list[bytes]:
        """Each decoy's observation of this tick."""
        w = self.world
        return [msgpack.packb({"episode": self.episode, "tick": w.tick,
                               "data": to_wire(w.observe(i))}) for i in range(w.n_agents)]

    def step(self, actions: list[bytes]) -> None:
        """Step on the decoys' actions, record, and start the next episode at the end."""
        headings: list[Payload | None] = [None] * self.world.n_agents
        for payload in actions:
            action = msgpack.unpackb(payload)
            headings[action["agent"]] = action["data"]
        self.world.step(headings)
        self.world.record()
        if self.world.done():
            self.episode += 1
            self.world.reset(self.episode)


class BareDecoy:
    """Decoy ``i`` of a bare lock-step tick: its learner's act on each observation and its
    peers' forecasts (said with their last actions), its action and forecast sent back as
    one plain msgpack map. No validation, inbox, links or checkpoints."""

    def __init__(self, i: int, n_agents: int) -> None:
        self.i, self.n_agents = i, n_agents
        self.decoy = HoneypotDecoy(WorldParams(n_agents=n_agents), LearnerParams(), i)
        self.episode = -1
        self.forecasts: dict[int, tuple[int, int, Any]] = {}  # peer → episode, tick, share

    def hear(self, payload: bytes) -> None:
        """A peer's action: keep its forecast."""
        action = msgpack.unpackb(payload)
        if action["forecast"] is not None:
            self.forecasts[action["agent"]] = (action["episode"], action["tick"] + 1,
                                               action["forecast"])

    def act(self, payload: bytes) -> bytes:
        """The action for one observation."""
        obs = msgpack.unpackb(payload)
        episode, tick = obs["episode"], obs["tick"]
        if episode != self.episode:
            self.episode = episode
            self.decoy.start(run_seeds(episode, self.n_agents).agents[self.i])
        peers = {j: Heard(from_wire(share), tick, 0)
                 for j, (e, t, share) in self.forecasts.items() if (e, t) == (episode, tick)}
        decision = self.decoy.act(tick, from_wire(obs["data"]), peers)
        forecast = None if decision.forecast is None else to_wire(decision.forecast)
        return msgpack.packb({"agent": self.i, "episode": episode, "tick": tick,
                              "data": decision.action, "report": decision.report,
                              "forecast": forecast})


async def echo(endpoint: str, prefix: str) -> None:
    """Serve pings until an empty one arrives."""
    async with ZenohTransport.open(SessionConfig(connect=(endpoint,))) as t:
        pings = t.subscribe(f"{prefix}/ping")
        token = t.declare_token(f"{prefix}/ready")
        async for d in pings:
            t.publish(f"{prefix}/pong", d.payload)
            if not d.payload:
                break
        token.close()


async def tick_agent(endpoint: str, prefix: str, i: int, n: int, message_bytes: int,
                     bare: bool = False) -> None:
    """Decoy ``i`` of the no-work lock-step tick (or, ``bare``, of the bare tick): it takes
    in the others' messages at each of its ticks, as a decoy process does."""
    session = SessionConfig(mode="client", connect=(endpoint,))
    decoy = BareDecoy(i, n) if bare else None
    async with ZenohTransport.open(session) as t:
        obs = t.subscribe(f"{prefix}/obs/{i}")
        peers = t.subscribe(f"{prefix}/action/*", pulled=True)  # as a lock-step run's
        token = t.declare_token(f"{prefix}/ready/{i}")
        message = b"a" * message_bytes
        cpu0, ticks = 0.0, 0
        async for d in obs:
            if ticks == 0:
                cpu0 = process_cpu_s()
            if not d.payload:
                break
            ticks += 1
            heard = peers.take()
            if decoy is not None:
                for p in heard:
                    decoy.hear(p.payload)
                message = decoy.act(d.payload)
            t.publish(f"{prefix}/action/{i}", message, remote_only=True)
        cpu = process_cpu_s() - cpu0
        # The others' last states may still be on their way: wait for them (a little).
        for _ in range(200):
            peers.take()
            if peers.received >= (n - 1) * ticks:
                break
            await asyncio.sleep(0.01)
        t.publish(f"{prefix}/done/{i}", msgpack.packb({"cpu_s": cpu, "heard": peers.received}))
        token.close()
        await asyncio.sleep(0.2)  # let the report leave before the session closes


if __name__ == "__main__":
    if sys.argv[1] == "rtt":
        event_loop.run(echo(sys.argv[2], sys.argv[3]))
    else:
        i, n, size = map(int, sys.argv[4:7])
        event_loop.run(tick_agent(sys.argv[2], sys.argv[3], i, n, size,
                                  bare=sys.argv[7:] == ["bare"]))
