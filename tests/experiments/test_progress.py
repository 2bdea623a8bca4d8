"""What the launcher says while a run goes: progress within an episode, each episode's
health, and a warning when the decoys did not keep up."""

from __future__ import annotations

import asyncio

from comms.codec import encode
from comms.memory import MemoryHub, MemoryTransport
from comms.messages import EpisodeEnd, Progress
from experiments.processes import _print_progress, health_warning


def test_a_run_whose_decoys_fell_behind_is_flagged() -> None:
    assert health_warning(0, 2400) is None
    assert health_warning(24, 2400) is None  # 1 %: within what a busy machine does
    warning = health_warning(1612, 2384)
    assert warning is not None and "1612 of 2384" in warning and "68 %" in warning


async def test_progress_lines_within_and_after_episodes() -> None:
    hub = MemoryHub()
    world, launcher = MemoryTransport(hub), MemoryTransport(hub)
    control = launcher.subscribe("control")
    said: list[str] = []
    task = asyncio.create_task(_print_progress(control, 2, said.append))
    await asyncio.sleep(0)
    for msg in (Progress(episode=0, tick=100), EpisodeEnd(
            episode=0, ticks=199, late_actions=400, actions=800, max_tick_jitter_ms=3.5),
            Progress(episode=1, tick=50)):
        world.publish("control", encode(msg))
        await asyncio.sleep(0.01)
    task.cancel()
    assert "episode 1/2: tick 100" in said[0] and "ETA" not in said[0]  # no estimate yet
    assert "400 late actions" in said[1] and "3.5 ms" in said[1]
    assert said[2].startswith("  warning: 400 of 800 actions (50 %)")
    assert "episode 2/2: tick 50" in said[3] and "ETA" in said[3]  # from episode 1's length
