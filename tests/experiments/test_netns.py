"""Across machines: the world and the decoys in separate network namespaces (separate
network stacks joined by a veth pair, real TCP between them, no loopback shortcut)."""

from __future__ import annotations

import json
import os
import secrets
import shutil
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from experiments.config import ExperimentConfig
from experiments.records import write_atomic
from experiments.scenarios.honeypot.batch import run_inprocess
from experiments.scenarios.honeypot.records import read_trace
from experiments.toml_out import to_toml


@dataclass
class Hosts:
    world_ns: str
    decoy_ns: str
    world_ip: str
    decoy_dev: str


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=False)


@pytest.fixture
def hosts() -> Iterator[Hosts]:
    """Two test hosts: namespaces of our own, joined by a veth pair."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    if shutil.which("ip") is None or shutil.which("tc") is None:
        pytest.skip("iproute2 (ip, tc) is not installed")
    tag = secrets.token_hex(3)
    w, d = f"dnw{tag}", f"dnd{tag}"
    if _ip("netns", "add", w).returncode != 0:
        pytest.skip("cannot create network namespaces here")
    _ip("netns", "add", d)
    octet = int(tag[:2], 16) % 200 + 20
    world_ip, decoy_ip = f"10.213.{octet}.1", f"10.213.{octet}.2"
    try:
        steps = [
            ("link", "add", f"vw{tag}", "type", "veth", "peer", "name", f"vd{tag}"),
            ("link", "set", f"vw{tag}", "netns", w), ("link", "set", f"vd{tag}", "netns", d),
            ("-n", w, "addr", "add", f"{world_ip}/24", "dev", f"vw{tag}"),
            ("-n", d, "addr", "add", f"{decoy_ip}/24", "dev", f"vd{tag}"),
            ("-n", w, "link", "set", f"vw{tag}", "up"), ("-n", d, "link", "set", f"vd{tag}", "up"),
            ("-n", w, "link", "set", "lo", "up"), ("-n", d, "link", "set", "lo", "up"),
        ]
        for step in steps:
            r = _ip(*step)
            if r.returncode != 0:
                pytest.skip(f"cannot build the test network: ip {' '.join(step)}: {r.stderr}")
        yield Hosts(w, d, world_ip, f"vd{tag}")
    finally:
        _ip("netns", "del", w)
        _ip("netns", "del", d)


def _run(hosts: Hosts, tmp: Path, cfg: ExperimentConfig, run: str) -> dict[str, object]:
    """`decoynet world` on one host and `decoynet agent` (4 decoys) on the other."""
    tmp.mkdir(parents=True, exist_ok=True)
    config = tmp / "config.toml"
    write_atomic(config, to_toml(cfg.model_dump(mode="json")))
    cli = [sys.executable, "-m", "experiments.cli"]
    endpoint = f"tcp/{hosts.world_ip}:7447"
    world = subprocess.Popen(
        ["ip", "netns", "exec", hosts.world_ns, *cli, "world", "--run-id", run, "--config",
         str(config), "--out", str(tmp), "--listen", endpoint],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    agents = subprocess.Popen(
        ["ip", "netns", "exec", hosts.decoy_ns, *cli, "agent", "--run-id", run, "--id",
         "0,1,2,3", "--connect", endpoint],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        w_out, _ = world.communicate(timeout=120)
        a_out, _ = agents.communicate(timeout=30)
    finally:
        for p in (world, agents):
            if p.poll() is None:
                p.kill()
    assert world.returncode == 0, w_out.decode()[-2000:]
    assert agents.returncode == 0, a_out.decode()[-2000:]
    result: dict[str, object] = json.loads((tmp / "world.json").read_text())
    return result


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_world_and_decoys_on_separate_hosts(hosts: Hosts, tmp_path: Path, run_id: str) -> None:
    # The two hosts really are apart: the decoy host cannot reach the world on loopback.
    probe = subprocess.run(["ip", "netns", "exec", hosts.decoy_ns, "ip", "-4", "addr"],
                           capture_output=True, text=True, check=True).stdout
    assert hosts.world_ip not in probe

    cfg = ExperimentConfig.model_validate({"seed": 13})
    report = _run(hosts, tmp_path / "clean", cfg, run_id + "c")
    assert report["complete"]
    trace, _ = read_trace(tmp_path / "clean" / "trace.csv", cfg.world, cfg.learner, 13)
    ref = run_inprocess(cfg.world, cfg.learner, [13])
    for name in ("ft", "attacker", "heading", "reward", "end_tick"):
        assert np.array_equal(getattr(trace, name), getattr(ref, name), equal_nan=True), name

    # decoynet's own faults across the hosts, under a kernel rate limit on the veth.
    tbf = subprocess.run(["ip", "netns", "exec", hosts.decoy_ns, "tc", "qdisc", "add", "dev",
                          hosts.decoy_dev, "root", "tbf", "rate", "2mbit", "burst", "64kbit",
                          "latency", "200ms"], capture_output=True, text=True, check=False)
    assert tbf.returncode == 0, tbf.stderr
    faulty = cfg.model_validate({**cfg.model_dump(mode="json"), "network": {
        "faults": {"default": {"drop_p": 0.2, "latency_ticks": 2, "jitter_ticks": 1}}},
        "runtime": {"action_deadline_s": 5.0, "peer_deadline_s": 5.0}})
    report = _run(hosts, tmp_path / "faulty", faulty, run_id + "f")
    assert report["complete"]
    links = report["links"]
    assert isinstance(links, dict)
    assert links["dropped"] / links["sent"] == pytest.approx(0.2, abs=0.02)
    events = (tmp_path / "faulty" / "links.csv").read_text().splitlines()[1:]
    delays = [int(e.split(",")[6]) for e in events if ",delayed," in e]
    assert delays and min(delays) >= 1 and max(delays) <= 3
    assert np.mean(delays) == pytest.approx(2.0, abs=0.15)  # 2 ± round(U(-1, 1))


ECHO = """
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind((sys.argv[1], 7999))
s.settimeout(20)
while True:
    data, peer = s.recvfrom(64)
    s.sendto(data, peer)
"""

PROBE = """
import json, socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.settimeout(0.5)
got, rtts = [], []
for k in range(int(sys.argv[2])):
    t0 = time.perf_counter(); s.sendto(k.to_bytes(4, "big"), (sys.argv[1], 7999))
    try:
        s.recvfrom(64); got.append(1); rtts.append(time.perf_counter() - t0)
    except TimeoutError:
        got.append(0)
print(json.dumps({"got": got, "rtts": rtts}))
"""


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_netem_cross_check(hosts: Hosts) -> None:
    """Where the kernel has netem: its delay, and its Gilbert–Elliott loss beside the same
    `gemodel p r 1-h 1-k` in decoynet's links."""
    from comms.links import FaultParams, UnreliableLinks

    r = subprocess.run(["ip", "netns", "exec", hosts.decoy_ns, "tc", "qdisc", "add", "dev",
                        hosts.decoy_dev, "root", "netem", "delay", "10ms", "loss", "gemodel",
                        "2%", "20%", "100%", "0%"], capture_output=True, text=True, check=False)
    if r.returncode != 0:
        pytest.skip(f"this kernel has no netem (tc: {r.stderr.strip()})")
    echo = subprocess.Popen(["ip", "netns", "exec", hosts.world_ns, sys.executable, "-c", ECHO,
                             hosts.world_ip])
    try:
        out = subprocess.run(["ip", "netns", "exec", hosts.decoy_ns, sys.executable, "-c",
                              PROBE, hosts.world_ip, "3000"], capture_output=True, text=True,
                             check=True, timeout=250).stdout
    finally:
        echo.kill()
    data = json.loads(out)
    assert np.median(data["rtts"]) >= 0.010
    lost = 1.0 - float(np.mean(data["got"]))
    adj = np.ones((2, 2), dtype=bool) & ~np.eye(2, dtype=bool)
    ours = UnreliableLinks(FaultParams.model_validate(
        {"default": {"gilbert_elliott": (0.02, 0.2, 1.0, 0.0)}}), adj, None, 1, 0.1)
    ours_lost = np.mean([not ours.decide(0, 1, s).deliver for s in range(3000)])
    assert lost == pytest.approx(0.02 / 0.22, abs=0.03)
    assert lost == pytest.approx(ours_lost, abs=0.04)
