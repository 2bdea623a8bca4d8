"""A secured run: mutual TLS keeps strangers out; access control keeps decoys to their keys."""

from __future__ import annotations

import asyncio
import json
from contextlib import AsyncExitStack
from pathlib import Path

import numpy as np
import pytest

from comms import secure
from comms.codec import encode
from comms.keys import Keys
from comms.session import SessionConfig
from comms.transport import Subscription
from comms.zenoh_transport import ZenohTransport
from experiments.config import ExperimentConfig
from experiments.processes import LaunchOptions, free_port, launch
from experiments.scenarios.honeypot.batch import run_inprocess
from experiments.scenarios.honeypot.records import read_trace
from tests.nodes import honeypot_action


def _drain(sub: Subscription) -> list[tuple[str, bytes]]:
    out = []
    while (d := sub.get_nowait()) is not None:
        out.append((d.key, d.payload))
    return out


async def test_strangers_and_forgers_are_refused(tmp_path: Path, run_id: str) -> None:
    secure.init(tmp_path, run_id, 4)
    other_ca = tmp_path / "other"
    secure.init(other_ca, run_id, 4)  # valid-looking, but another CA
    k = Keys(run_id)
    ep = f"tls/127.0.0.1:{free_port()}"
    world_cfg = SessionConfig(listen=(ep,), config_file=tmp_path / "world.json5")
    async with AsyncExitStack() as stack:
        world = await stack.enter_async_context(ZenohTransport.open(world_cfg))
        actions = world.subscribe(k.actions)
        tokens = world.watch_tokens(k.alive_agents)
        agent1 = await stack.enter_async_context(ZenohTransport.open(SessionConfig(
            connect=(ep,), config_file=tmp_path / "agent-1.json5")))
        stranger = await stack.enter_async_context(ZenohTransport.open(SessionConfig(
            connect=(ep,), config_file=other_ca / "agent-3.json5")))
        plain = await stack.enter_async_context(ZenohTransport.open(SessionConfig(
            connect=(ep.replace("tls/", "tcp/"),))))
        agent1.declare_token(k.alive_agent(1))
        agent1.declare_token(k.alive_agent(2))  # another decoy's token
        await asyncio.sleep(0.5)
        for t, payload in ((agent1, b"own"), (stranger, b"stranger"), (plain, b"plain")):
            t.publish(k.action(1), payload)
        agent1.publish(k.action(2), b"forged")
        agent1.publish(k.obs(0), b"forged world")
        await asyncio.sleep(0.5)
        assert _drain(actions) == [(k.action(1), b"own")]
        assert [key for key, _ in _drain(tokens)] == [k.alive_agent(1)]


def test_init_writes_every_role(tmp_path: Path) -> None:
    paths = secure.init(tmp_path, "r1", 2)
    assert {p.name for p in paths} == {"world.json5", "router.json5", "watcher.json5",
                                      "agent-0.json5", "agent-1.json5"}
    cfg = json.loads((tmp_path / "agent-0.json5").read_text())
    assert cfg["transport"]["link"]["tls"]["enable_mtls"] is True
    assert cfg["access_control"]["default_permission"] == "deny"
    assert (tmp_path / "ca.key").stat().st_mode & 0o077 == 0


def test_certificates_of_another_ca_are_named_at_once(tmp_path: Path) -> None:
    import shutil

    from comms.errors import UsageError

    secure.init(tmp_path / "a", "r1", 4)
    secure.init(tmp_path / "b", "r1", 4)
    secure.check_issued(tmp_path / "a", secure.roles(4))  # one init: all issued by its CA
    for name in ("agent-2.pem", "agent-2.key"):  # a file of another init beside them
        shutil.copy(tmp_path / "b" / name, tmp_path / "a" / name)
    with pytest.raises(UsageError, match=r"agent-2\.pem were not issued by its ca\.pem"):
        secure.check_issued(tmp_path / "a", secure.roles(4))


@pytest.mark.slow
@pytest.mark.timeout(180)
async def test_a_secured_run_under_attack_equals_a_clean_one(tmp_path: Path,
                                                             run_id: str) -> None:
    creds = tmp_path / "creds"
    secure.init(creds, run_id, 4)
    cfg = ExperimentConfig.model_validate({"seed": 6, "world": {"max_time_s": 10.0}})
    endpoint = f"tls/127.0.0.1:{free_port()}"
    k = Keys(run_id)

    outsider_creds = tmp_path / "outsider"
    secure.init(outsider_creds, run_id, 4)  # the right roles, signed by another CA

    async def attack() -> int:
        sent = 0
        async with AsyncExitStack() as stack:
            forger = await stack.enter_async_context(ZenohTransport.open(SessionConfig(
                connect=(endpoint,), config_file=creds / "agent-1.json5")))
            outsider = await stack.enter_async_context(ZenohTransport.open(SessionConfig(
                connect=(endpoint,), config_file=outsider_creds / "agent-0.json5")))
            for tick in range(300):
                for victim in (0, 2, 3):
                    forged = encode(honeypot_action(0, tick % 100, victim, 0))
                    forger.publish(k.action(victim), forged)
                    outsider.publish(k.action(victim), forged)
                    sent += 2
                await asyncio.sleep(0.01)
        return sent

    run = asyncio.ensure_future(launch(cfg, LaunchOptions(
        out=tmp_path / "run", run_id=run_id, listen=endpoint, secure=creds)))
    await asyncio.sleep(1.0)
    sent = await attack()
    result = await run
    assert sent == 1800 and result.complete
    trace, _ = read_trace(tmp_path / "run" / "trace.csv", cfg.world, cfg.learner, 6)
    ref = run_inprocess(cfg.world, cfg.learner, [6])
    for name in ("ft", "attacker", "heading", "reward", "end_tick"):
        assert np.array_equal(getattr(trace, name), getattr(ref, name), equal_nan=True)
    # The forgeries never reached the world: nothing was even refused by it.
    assert result.world["rejected_by_world"] == {}


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_a_secured_run_is_watched_with_the_watchers_credentials(tmp_path: Path,
                                                               run_id: str) -> None:
    import signal
    import subprocess
    import sys
    import time

    creds = tmp_path / "creds"
    secure.init(creds, run_id, 4)
    endpoint = f"tls/127.0.0.1:{free_port()}"
    cli = [sys.executable, "-m", "experiments.cli"]
    # One episode that lasts until the run is stopped: the watcher sees it go on, however
    # fast this machine ticks.
    run = subprocess.Popen([*cli, "run", "--run-id", run_id, "--secure", str(creds),
                            "--scenario", "null", "--set", "world.ticks=10000000",
                            "--listen", endpoint, "--out", str(tmp_path / "run")],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        trace = tmp_path / "run" / "trace.csv"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (
                not trace.exists() or len(trace.read_text().splitlines()) < 40):
            time.sleep(0.2)
        watch = subprocess.run([*cli, "watch", "--connect", endpoint, "--run-id", run_id,
                                "--zenoh-config", str(creds / "watcher.json5"), "--every",
                                "0.3", "--for", "2"], capture_output=True, text=True,
                               timeout=60, check=False)
    finally:
        run.send_signal(signal.SIGINT)
        run.communicate(timeout=30)
    assert watch.returncode == 0, watch.stderr
    ticks = [int(x.split(" tick ")[1].split()[0]) for x in watch.stdout.splitlines()
             if " tick " in x]
    assert len(ticks) >= 3 and ticks[-1] > ticks[0]  # it hears the run, live
