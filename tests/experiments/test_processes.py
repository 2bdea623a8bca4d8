"""Real OS processes over real Zenoh on loopback: the launcher, signals and failures."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from comms.loop import ENV, EventLoop, available
from experiments.config import ExperimentConfig
from experiments.processes import LaunchOptions, launch
from experiments.replay import replay
from experiments.scenarios.honeypot.batch import run_inprocess
from experiments.scenarios.honeypot.records import read_trace


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie still answers kill(0); it is dead for our purpose.
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.timeout(180)
@pytest.mark.parametrize("event_loop", ["asyncio", "uvloop"])
async def test_full_episode_over_processes_equals_in_process(
    tmp_path: Path, run_id: str, event_loop: EventLoop, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The paper scenario, world + 4 decoy processes, equals the in-process runner exactly,
    on either event loop."""
    if event_loop not in available():
        pytest.skip(f"{event_loop} is not installed")
    monkeypatch.setenv(ENV, event_loop)  # the children's loop
    cfg = ExperimentConfig.model_validate({"seed": 21})
    result = await launch(cfg, LaunchOptions(out=tmp_path, run_id=run_id))
    assert result.complete
    trace, _ = read_trace(tmp_path / "trace.csv", cfg.world, cfg.learner, 21)
    ref = run_inprocess(cfg.world, cfg.learner, [21])
    for name in ("ft", "attacker", "gamma", "heading", "reward", "max_avg_regret", "end_tick"):
        assert np.array_equal(getattr(trace, name), getattr(ref, name), equal_nan=True), name
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["seed"] == 21 and metrics["complete"] is True
    assert metrics["rejected"] == {}  # a clean run refuses nothing (the progress lines too)
    assert metrics["episodes"][0]["reached"] is True
    procs = json.loads((tmp_path / "processes.json").read_text())
    assert set(procs) == {"launcher", "world", "agent-0", "agent-1", "agent-2", "agent-3"}
    assert not any(_alive(pid) for role, pid in procs.items() if role != "launcher")
    df = pd.read_csv(tmp_path / "trace.csv")
    assert len(df) == 4 * (int(ref.end_tick[0]) + 1)
    record = json.loads((tmp_path / "run.json").read_text())
    assert record["status"] == "complete" and record["event_loop"] == event_loop


@pytest.mark.slow
@pytest.mark.timeout(120)
async def test_noisy_sensing_over_processes_equals_in_process(tmp_path: Path,
                                                              run_id: str) -> None:
    """Each decoy senses the HVA and its attacker with its own noise (and so forecasts
    nothing): the world and 4 decoy processes give the batch runner's episode exactly."""
    cfg = ExperimentConfig.model_validate({"seed": 11, "world": {
        "max_time_s": 12.0, "sensing_sigma_m": 15.0, "sensing_sigma_deg": 0.3}})
    assert (await launch(cfg, LaunchOptions(out=tmp_path, run_id=run_id))).complete
    trace, _ = read_trace(tmp_path / "trace.csv", cfg.world, cfg.learner, 11)
    ref = run_inprocess(cfg.world, cfg.learner, [11])
    exact = run_inprocess(cfg.world.model_copy(update={"sensing_sigma_m": 0.0,
                                                       "sensing_sigma_deg": 0.0}),
                          cfg.learner, [11])
    for name in ("ft", "heading", "reward", "max_avg_regret"):
        assert np.array_equal(getattr(trace, name), getattr(ref, name), equal_nan=True), name
    assert not np.array_equal(ref.reward, exact.reward, equal_nan=True)  # the noise acts
    decisions = pd.read_csv(tmp_path / "decisions.csv")
    assert not decisions[[f"forecast_{j}" for j in range(4)]].eq(1).any().any()


@pytest.mark.slow
@pytest.mark.timeout(120)
async def test_tasks_mode_hosts_several_decoys_per_process(tmp_path: Path, run_id: str) -> None:
    cfg = ExperimentConfig.model_validate({"seed": 4, "world": {"max_time_s": 2.0}})
    result = await launch(cfg, LaunchOptions(out=tmp_path, run_id=run_id, agents_per_process=3))
    assert result.complete
    procs = json.loads((tmp_path / "processes.json").read_text())
    assert set(procs) == {"launcher", "world", "agent-0-2", "agent-3"}
    trace, _ = read_trace(tmp_path / "trace.csv", cfg.world, cfg.learner, 4)
    assert np.array_equal(trace.ft, run_inprocess(cfg.world, cfg.learner, [4]).ft)


def _start_run(tmp_path: Path, *args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "experiments.cli", "run", "--out", str(tmp_path), *args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )


def _wait_for_rows(path: Path, rows: int, timeout_s: float = 60.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if path.exists() and len(path.read_text().splitlines()) > rows:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} never reached {rows} rows")


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_every_child_and_keeps_the_record(tmp_path: Path, sig: int) -> None:
    proc = _start_run(tmp_path, "--realtime", "--seed", "1")
    _wait_for_rows(tmp_path / "trace.csv", 40)
    procs = json.loads((tmp_path / "processes.json").read_text())
    t0 = time.monotonic()
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=30)
    assert time.monotonic() - t0 < 10.0
    assert proc.returncode == 130, out.decode()
    assert not any(_alive(pid) for pid in procs.values())
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["status"] == "interrupted"
    df = pd.read_csv(tmp_path / "trace.csv")
    assert len(df) >= 40
    assert json.loads((tmp_path / "world.json").read_text())["complete"] is False


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_dead_decoy_leaves_the_world_going_and_fails_the_launcher(tmp_path: Path) -> None:
    """SIGKILL a decoy: the world goes on without it; the launcher then reports it."""
    proc = _start_run(tmp_path, "--seed", "1", "--episodes", "2", "--json",
                      str(tmp_path / "r.json"))
    _wait_for_rows(tmp_path / "trace.csv", 200)
    procs = json.loads((tmp_path / "processes.json").read_text())
    os.kill(procs["agent-2"], signal.SIGKILL)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode != 0
    result = json.loads((tmp_path / "r.json").read_text())  # written all the same
    assert len(result["episodes"]) == 2 and result["outages"][0]["agent"] == 2
    # A process died of an error: the run is never complete, however far the world got.
    assert not result["complete"]
    assert json.loads((tmp_path / "run.json").read_text())["status"] == "failed"
    assert "agent-2 exited with status -9" in out.decode()
    assert not any(_alive(pid) for pid in procs.values())
    world = json.loads((tmp_path / "world.json").read_text())
    assert world["complete"] is True
    (outage,) = world["outages"]
    assert outage["agent"] == 2 and outage["to_tick"] is None
    df = pd.read_csv(tmp_path / "trace.csv")
    assert set(df["episode"]) == {0, 1}
    gone = df[(df["agent"] == 2) & (df["episode"] == 1)]
    assert gone["action_heading"].isna().all()  # its FT kept its heading, every tick counted
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert len(metrics["episodes"]) == 2 and metrics["outages"] == world["outages"]
    assert replay(tmp_path).episodes == metrics["episodes"]  # the lost decoy, replayed


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_restarted_decoy_rejoins_from_its_checkpoint(tmp_path: Path) -> None:
    proc = _start_run(tmp_path, "--seed", "2", "--realtime", "--speed", "4",
                      "--restart", "on-failure")
    _wait_for_rows(tmp_path / "trace.csv", 4 * 60)
    procs = json.loads((tmp_path / "processes.json").read_text())
    os.kill(procs["agent-1"], signal.SIGKILL)
    out, _ = proc.communicate(timeout=90)
    assert proc.returncode == 0, out.decode()
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["status"] == "complete" and run["restarts"] == {"agent-1": 1}
    world = json.loads((tmp_path / "world.json").read_text())
    (outage,) = world["outages"]
    assert outage["agent"] == 1 and outage["to_tick"] is not None
    # Acting again about a third of a second after the kill here (14 ticks of 25 ms); the
    # bound (a restart, imports included, on a machine at load 10) only catches a hang.
    assert (outage["to_tick"] - outage["from_tick"]) * 0.1 / 4 <= 20.0
    assert "from its checkpoint" in (tmp_path / "logs" / "agent-1.log").read_text()
    df = pd.read_csv(tmp_path / "trace.csv")
    after = df[df["tick"] >= outage["to_tick"]]
    acted = after.groupby(after["agent"] == 1)["action_heading"].apply(lambda a: a.notna().mean())
    # Back in the game: it acts in its ticks about as often as the others do in the same
    # ticks (on a loaded machine real-time decoys miss ticks, the rejoined one too).
    assert acted[True] > 0 and acted[True] >= 0.5 * acted[False]
    procs = json.loads((tmp_path / "processes.json").read_text())
    assert not any(_alive(pid) for pid in procs.values())
    assert len(run["pids"]["agent-1"]) == 2
    # The record says where the new process joined and which checkpoint it resumed from;
    # the replay recomputes the run from it, bit for bit.
    decisions = pd.read_csv(tmp_path / "decisions.csv")
    joined = decisions[(decisions["agent"] == 1) & (decisions["joined"] == 1)]
    assert len(joined) == 2 and joined["checkpoint_tick"].iloc[1] >= 0
    found = replay(tmp_path)
    assert found.episodes == json.loads((tmp_path / "metrics.json").read_text())["episodes"]


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_dead_world_stops_every_decoy_with_a_clear_error(tmp_path: Path) -> None:
    proc = _start_run(tmp_path, "--seed", "1", "--realtime")
    _wait_for_rows(tmp_path / "trace.csv", 40)
    procs = json.loads((tmp_path / "processes.json").read_text())
    os.kill(procs["world"], signal.SIGKILL)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert "world exited with status -9" in out.decode()
    assert not any(_alive(pid) for pid in procs.values())
    for i in range(4):
        log = (tmp_path / "logs" / f"agent-{i}.log").read_text()
        assert "the world process left the run before it ended" in log
    assert len(pd.read_csv(tmp_path / "trace.csv")) >= 40  # kept what was recorded


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_watch_shows_a_running_run_from_its_endpoint(tmp_path: Path) -> None:
    port = _free_port()
    run = _start_run(tmp_path, "--seed", "3", "--realtime", "--speed", "5", "--listen",
                     f"tcp/127.0.0.1:{port}")
    try:
        _wait_for_rows(tmp_path / "trace.csv", 8)
        watch = subprocess.run(
            [sys.executable, "-m", "experiments.cli", "watch", "--connect",
             f"tcp/127.0.0.1:{port}", "--every", "0.2", "--for", "2"],
            capture_output=True, text=True, timeout=60, check=False)
    finally:
        run.send_signal(signal.SIGINT)
        run.communicate(timeout=30)
    assert watch.returncode == 0, watch.stderr
    lines = [x for x in watch.stdout.splitlines() if " tick " in x]
    assert len(lines) >= 3
    assert "miss" in lines[-1] and "separation" in lines[-1] and "honeypot" in lines[-1]
    ticks = [int(x.split(" tick ")[1].split()[0]) for x in lines]
    assert ticks[-1] > ticks[0]  # live: the tick advances


def _free_port() -> int:
    from experiments.processes import free_port

    return free_port()


@pytest.mark.slow
@pytest.mark.timeout(120)
async def test_decoys_by_hand_fail_fast_with_the_cause(tmp_path: Path) -> None:
    """Decoys started by hand with only --connect: a wrong run id and a duplicate id stop
    within seconds, saying why; the world's session routes between the right ones."""
    from comms.keys import Keys
    from comms.session import SessionConfig
    from comms.zenoh_transport import ZenohTransport

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    cli = [sys.executable, "-m", "experiments.cli"]
    config = tmp_path / "c.toml"
    config.write_text("[world]\nmax_time_s = 2.0\n")
    world = subprocess.Popen([*cli, "world", "--run-id", "A", "--config", str(config),
                              "--out", str(tmp_path / "run"), "--listen", endpoint],
                             stderr=subprocess.PIPE, text=True)
    decoys: list[subprocess.Popen[bytes]] = []
    try:
        wrong = subprocess.run([*cli, "agent", "--run-id", "B", "--id", "0", "--connect",
                                endpoint], capture_output=True, text=True, timeout=60)
        assert wrong.returncode != 0 and "serves run(s) ['A']" in wrong.stderr
        decoys.append(subprocess.Popen([*cli, "agent", "--run-id", "A", "--id", "0",
                                        "--connect", endpoint]))
        async with ZenohTransport.open(SessionConfig(mode="client",
                                                     connect=(endpoint,))) as probe:
            while not await probe.present_tokens(Keys("A").alive_agent(0)):
                await asyncio.sleep(0.1)
        twin = subprocess.run([*cli, "agent", "--run-id", "A", "--id", "0", "--connect",
                               endpoint], capture_output=True, text=True, timeout=60)
        assert twin.returncode == 2 and "already run" in twin.stderr
        decoys += [subprocess.Popen([*cli, "agent", "--run-id", "A", "--id", str(i),
                                     "--connect", endpoint]) for i in (1, 2, 3)]
        _, said = world.communicate(timeout=60)
        assert world.returncode == 0  # clients of the world only: the run completes
        assert " left " not in said  # decoys leaving at the end are not news
        for p in decoys:
            assert p.wait(timeout=30) == 0
    finally:
        if world.poll() is None:
            world.kill()
        for q in decoys:
            if q.poll() is None:
                q.kill()
    run_dir = tmp_path / "run"  # the world by hand writes the run directory of `run`
    assert json.loads((run_dir / "world.json").read_text())["complete"]
    assert json.loads((run_dir / "run.json").read_text())["status"] == "complete"
    assert json.loads((run_dir / "metrics.json").read_text())["episodes"]
    assert "max_time_s = 2.0" in (run_dir / "config.toml").read_text()


def _pty_watch(argv: list[str], seconds: float) -> str:
    """Run ``decoynet watch …`` in a pseudo-terminal for ``seconds``; all it drew."""
    import pty
    import select

    leader, follower = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "experiments.cli", "watch", *argv],
                            stdin=follower, stdout=follower, stderr=subprocess.DEVNULL,
                            env={**os.environ, "COLUMNS": "160", "LINES": "40"})
    os.close(follower)
    out = b""
    deadline = time.monotonic() + seconds + 30
    while time.monotonic() < deadline:
        ready, _, _ = select.select([leader], [], [], 0.5)
        if ready:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # the watcher closed the terminal
                break
            if not chunk:
                break
            out += chunk
        elif proc.poll() is not None:
            break
    proc.wait(timeout=30)
    os.close(leader)
    return out.decode(errors="replace")


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_the_live_view_in_a_terminal(tmp_path: Path) -> None:
    """A matrix game watched in a pseudo-terminal: a table redrawn twice a second with each
    player's report, ages, late actions and link loss, and the CCE gap of the play."""
    port = _free_port()
    run = subprocess.Popen(
        [sys.executable, "-m", "experiments.cli", "run", "--scenario", "matrix", "--set",
         "world.rounds=20000", "--drop", "0.2", "--listen",
         f"tcp/127.0.0.1:{port}", "--out", str(tmp_path)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for_rows(tmp_path / "trace.csv", 40)
        screen = _pty_watch(["--connect", f"tcp/127.0.0.1:{port}", "--every", "0.25",
                             "--for", "3"], 3)
    finally:
        run.send_signal(signal.SIGINT)
        run.communicate(timeout=30)
    for header in ("agent", "regret", "late", "loss so far on its links"):
        assert header in screen, header
    assert "CCE gap" in screen and "CE gap" in screen
    frames = screen.count("run ")
    assert frames >= 4  # redrawn at least twice a second over 3 s (margin for a busy host)
