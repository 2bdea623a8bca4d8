"""Faults from outside a live run: a garbage client's flood, on an open and a secured run."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path

import pandas as pd
import pytest

from comms import secure
from comms.errors import TransportError
from comms.session import SessionConfig
from comms.zenoh_transport import ZenohTransport
from experiments.config import ExperimentConfig
from experiments.nemesis import flood
from experiments.processes import free_port, run_in_memory


@pytest.mark.slow
@pytest.mark.timeout(300)
async def test_a_flood_on_an_open_run_changes_nothing(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    flooded = tmp_path / "flooded"
    run = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "experiments.cli", "run", "--seed", "3", "--episodes", "2",
        "--set", "world.max_time_s=30", "--listen", endpoint, "--out", str(flooded),
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT)
    stop = asyncio.Event()
    flooding = asyncio.ensure_future(flood(endpoint, stop))
    out, _ = await run.communicate()
    stop.set()
    sent = await flooding
    assert run.returncode == 0, out.decode()[-3000:]
    assert sent.sent > 1000 and any(k.endswith("/action") for k in sent.keys)
    cfg = ExperimentConfig.model_validate({"seed": 3, "episodes": 2,
                                           "world": {"max_time_s": 30.0}})
    clean = await run_in_memory(cfg, tmp_path / "clean")
    metrics = json.loads((flooded / "metrics.json").read_text())
    assert len(metrics["episodes"]) == 2 and metrics["episodes"] == clean.episodes
    pd.testing.assert_frame_equal(pd.read_csv(flooded / "trace.csv"),
                                  pd.read_csv(tmp_path / "clean" / "trace.csv"))
    world = json.loads((flooded / "world.json").read_text())
    assert world["outages"] == [] and world["complete"]
    assert world["rejected"]["msgpack"] > 0 and world["rejected"]["not_a_map"] > 0
    assert world["rejected"].get("oversized", 0) == 0  # dropped by Zenoh, before Python


async def test_a_secured_run_refuses_the_flood_at_connection(tmp_path: Path,
                                                             run_id: str) -> None:
    secure.init(tmp_path, run_id, 4)
    secure.init(tmp_path / "other", run_id, 4)  # valid-looking, of another CA
    ep = f"tls/127.0.0.1:{free_port()}"
    router = SessionConfig(mode="router", listen=(ep,), config_file=tmp_path / "world.json5")
    async with ZenohTransport.open(router):
        for credentials in (None, tmp_path / "other" / "agent-0.json5"):
            session = SessionConfig(mode="client", connect=(ep,), config_file=credentials,
                                    connect_timeout_s=1.0)
            with pytest.raises(TransportError, match="cannot open a Zenoh session"):
                await flood(ep, asyncio.Event(), session=session)
