"""The ambush as an animation: one frame per ``every`` ticks (and the last), the scene
moving from frame to frame."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from PIL import Image, ImageSequence

from experiments.scenarios.honeypot.animation import animate
from experiments.scenarios.honeypot.batch import run_inprocess
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world_params import WorldParams


def test_an_episode_becomes_a_gif_whose_frames_move(tmp_path: Path) -> None:
    world = WorldParams(max_time_s=4.0)
    trace = run_inprocess(world, LearnerParams(), [0])
    paths = animate(world, trace, tmp_path, every=10)
    assert paths[0] == tmp_path / "ambush.gif"
    end = int(trace.end_tick[0]) + 1
    with Image.open(paths[0]) as gif:
        frames = [np.asarray(f.convert("RGB"), dtype=int) for f in ImageSequence.Iterator(gif)]
    assert len(frames) == len({*range(0, end, 10), end - 1})
    assert frames[0].shape == (400, 800, 3)
    assert np.abs(frames[0] - frames[-1]).sum() > 0  # the engagement moved
    if shutil.which("ffmpeg") is not None:  # and the same as a video
        assert paths[1] == tmp_path / "ambush.mp4" and paths[1].stat().st_size > 0
    else:
        assert len(paths) == 1
