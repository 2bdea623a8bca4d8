"""``decoynet dashboard``: the follower that feeds its pages (on the in-memory transport), and
the page itself in headless Chromium against a live multi-process run over Zenoh with a
partition."""

from __future__ import annotations

import asyncio
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from comms.codec import encode
from comms.keys import Keys
from comms.memory import MemoryHub, MemoryTransport
from comms.messages import Action, Info, Observation, Shutdown
from experiments.dashboard import Follower, age_matrix, loss_matrix, status_lines
from experiments.watch import subscribe


def _info(run: str) -> Info:
    return Info(run=run, scenario="null", schema_name="null", schema_version=1, n_agents=3,
                episodes=1, seed=0, world={"ticks": 100}, learner={})


def _tick(t: MemoryTransport, keys: Keys, tick: int, heard_tick: dict[int, int],
          lost_from: int | None = None) -> None:
    """Every agent senses and acts at ``tick``; agent 2 heard each peer last at
    ``heard_tick``; ``lost_from``'s message to agent 2 was lost."""
    for i in range(3):
        t.publish(keys.obs(i), encode(Observation(schema_name="null", schema_version=1,
                                                  episode=0, tick=tick, agent=i,
                                                  data={"x": 0.0})))
        heard = tuple((p, heard_tick.get(p, tick), False) for p in range(3) if p != i)
        events = ((tick, lost_from, "partitioned", 0),) if i == 2 and lost_from is not None \
            else ()
        t.publish(keys.action(i), encode(Action(
            schema_name="null", schema_version=1, episode=0, tick=tick, agent=i,
            data={"a": 0}, report={"score": float(tick), "flag": True}, heard=heard,
            link_events=events)))


async def test_the_follower_draws_loss_ages_outages_and_follows_a_new_run() -> None:
    hub = MemoryHub()
    watcher, world = MemoryTransport(hub), MemoryTransport(hub)
    subs = subscribe(watcher, "*")
    follower = Follower()
    keys = Keys("run-a")
    world.publish(keys.info, encode(_info("run-a")))
    for tick in range(1, 21):  # agent 2 hears nothing of agent 0 after tick 5
        _tick(world, keys, tick, {0: min(tick, 5)}, lost_from=0 if tick > 5 else None)
        await asyncio.sleep(0)
        follower.fold(subs)
    run = follower.runs["run-a"]
    assert follower.current == "run-a" and run.samples[-1].tick == 20
    assert run.samples[-1].reports[1] == {"score": 20.0}  # numbers only: the flag is not
    loss = loss_matrix(run.view)
    assert loss[2, 0] == pytest.approx(15 / 20) and loss[2, 1] == 0.0 and np.isnan(loss[0, 0])
    ages = age_matrix(run.view)
    assert ages[2, 0] == 15 and ages[2, 1] == 0 and ages[0, 2] == 0
    assert (2, 0) in run.outages
    assert any("outage, agent 2 has not heard agent 0" in e for e in run.events)
    _tick(world, keys, 21, {})  # heard again
    await asyncio.sleep(0)
    follower.fold(subs)
    assert not run.outages and "hears agent 0 again" in run.events[-1]
    world.publish(keys.control, encode(Shutdown(complete=True)))
    await asyncio.sleep(0)
    follower.fold(subs)
    assert "over (complete)" in status_lines(run)[0]
    other = Keys("run-b")  # a new run on the same endpoint: the page follows it
    world.publish(other.info, encode(_info("run-b")))
    _tick(world, other, 1, {})
    await asyncio.sleep(0)
    follower.fold(subs)
    assert follower.current == "run-b"
    assert follower.runs["run-a"].samples[-1].tick == 21  # the last state stays


# --- the page in a real browser ---------------------------------------------------------

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")

PARTITION = """
[network.faults]
[[network.faults.schedule]]
kind = "partition"
at_s = 2.0
groups = { a = [0, 1], b = [2, 3] }
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _wait_for_port(port: int, timeout_s: float = 60.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise AssertionError(f"nothing listens on port {port}")


@pytest.fixture
def browser() -> Iterator[Any]:
    if CHROMIUM is None or DRIVER is None:
        pytest.skip("needs Debian's chromium and chromium-driver (.ci/run installs them)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1040,1250",
                "--hide-scrollbars"):
        opts.add_argument(arg)
    opts.binary_location = CHROMIUM
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    driver.set_script_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()


def _model(driver: Any, name: str, expression: str) -> Any:
    """``expression`` of the page's model called ``name`` (``m``), null while there is none."""
    return driver.execute_script(
        "const doc = Bokeh.documents[0]; const m = doc && doc.get_model_by_name("
        f"{name!r}); return m ? {expression} : null")


def _status(driver: Any) -> list[str]:
    return _model(driver, "status", "m.renderers[0].data_source.data.line") or []


def _pixels(driver: Any, name: str) -> np.ndarray:
    """What the page's figure ``name`` shows, legend aside, as RGB pixels ``(H, W, 3)``."""
    rgba = driver.execute_script(
        "const m = Bokeh.documents[0].get_model_by_name(arguments[0]);"
        "const legends = m.center.filter(r => r.type === 'Legend');"
        "legends.forEach(r => { r.visible = false; });"
        "const c = Bokeh.index.get_one(m).export().canvas;"
        "legends.forEach(r => { r.visible = true; });"
        "return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data)"
        ".concat([c.width, c.height])", name)
    width, height = rgba[-2:]
    return np.array(rgba[:-2], dtype=np.uint8).reshape(height, width, 4)[..., :3]


def _until(driver: Any, ready: Any, timeout_s: float = 60.0) -> Any:
    """What ``ready()`` gives once it gives something (not None)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        value = ready()
        if value is not None:
            return value
        time.sleep(0.2)
    raise AssertionError(f"the page never showed it; its status: {_status(driver)}")


def _tick_of(lines: list[str]) -> int:
    return int(lines[0].split(" tick ")[1].split()[0].rstrip(","))


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_the_page_follows_a_live_run_and_shows_its_partition(tmp_path: Path,
                                                            browser: Any) -> None:
    """A honeypot run (world + 4 decoy processes over Zenoh, real time) whose network is cut
    in two at 2 s: the page's numbers change between two moments, its plan view draws the
    false targets and the attackers, and its link picture shows the cut, lossless within
    each half, lossy across."""
    endpoint_port, page_port = _free_port(), _free_port()
    config = tmp_path / "partition.toml"
    config.write_text(PARTITION)
    run = subprocess.Popen(
        [sys.executable, "-m", "experiments.cli", "run", "--config", str(config), "--out",
         str(tmp_path / "run"), "--realtime", "--speed", "4", "--episodes", "1", "--listen",
         f"tcp/127.0.0.1:{endpoint_port}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    page = subprocess.Popen(
        [sys.executable, "-m", "experiments.cli", "dashboard", "--connect",
         f"tcp/127.0.0.1:{endpoint_port}", "--port", str(page_port)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        _wait_for_port(page_port)
        browser.get(f"http://127.0.0.1:{page_port}/")
        def ticking(after: int) -> list[str] | None:
            lines = _status(browser)
            return lines if lines and " tick " in lines[0] and _tick_of(lines) > after else None

        first = _until(browser, lambda: ticking(-1))
        later = _until(browser, lambda: ticking(_tick_of(first) + 5))  # the numbers change
        assert "miss" in " ".join(later)  # the honeypot's own status line

        def plan_drawn() -> np.ndarray | None:
            """The FTs (green triangles) and the attackers (red diamonds) in the plan view:
            several markers' worth of each colour (one marker is some 40 pixels)."""
            plan = _pixels(browser, "plan")
            return plan if _colour_count(plan, (44, 160, 44)) >= 40 and _colour_count(
                plan, (214, 39, 40)) >= 80 else None

        _until(browser, plan_drawn)

        def cut() -> np.ndarray | None:
            """The partition at tick 20: across the halves most messages lost, within none."""
            loss = _model(browser, "links", "m.renderers[0].data_source.data.image[0]")
            if loss is None:
                return None
            matrix = np.array(list(loss) if not isinstance(loss, dict) else
                              [loss[str(k)] for k in range(len(loss))], dtype=float)
            matrix = matrix.reshape(4, 4)
            across = np.r_[matrix[:2, 2:].ravel(), matrix[2:, :2].ravel()]
            within = np.array([matrix[0, 1], matrix[1, 0], matrix[2, 3], matrix[3, 2]])
            return matrix if across.min() > 0.3 and within.max() < 0.05 else None
        _until(browser, cut, timeout_s=90)
        links = _pixels(browser, "links")
        bright = (links[..., 0] > 180) & (links[..., 1] > 180) & (links[..., 2] < 120)
        assert bright.sum() > 100  # the lossy links drawn in Viridis' yellow end
        browser.save_screenshot(str(tmp_path / "dashboard.png"))
    finally:
        for proc in (page, run):
            proc.send_signal(signal.SIGINT)
        for proc in (page, run):
            try:
                proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()


def _colour_count(pixels: np.ndarray, rgb: tuple[int, int, int]) -> int:
    return int(np.all(np.abs(pixels.astype(int) - rgb) <= 8, axis=-1).sum())
