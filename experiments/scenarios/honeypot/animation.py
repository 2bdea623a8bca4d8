"""The ambush as an animation: the plan view of one episode, drawn as Fig. 3 draws it.

Each frame shows the whole engagement and a close-up that follows the HVA: the HVA and
the honeypot, each decoy's FT, the decoy itself and its attacker, with their trails so far;
and each attacker's range gate, the band of ranges within ``gate_m`` of the HVA's range
from it (an FT inside the band is a plausible target to the attacker's seeker, Algorithm 1
step 6), drawn as an arc across the HVA while the HVA is in the attacker's field of view
(where the gate binds). Written as an animated GIF (Pillow, which
matplotlib brings) and, where ``ffmpeg`` is on the PATH, as an MP4 too.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Wedge
from matplotlib.ticker import MaxNLocator

from experiments.scenarios.honeypot.batch import Trace
from experiments.scenarios.honeypot.world_params import WorldParams

mpl.use("Agg")
import matplotlib.pyplot as plt

#: Frames per second of the animation, and the ticks between two frames by default.
FPS = 15
EVERY = 6
#: Half the angle of the range gate's arc drawn across the HVA (degrees), and the margin of
#: the close-up around the HVA, the honeypot and the FTs (metres).
GATE_ARC_DEG = 3.0
NEAR_MARGIN_M = 250.0


def animate(world: WorldParams, trace: Trace, out: Path, b: int = 0, label: str = "",
            every: int = EVERY) -> list[Path]:
    """Write episode ``b`` of ``trace`` as ``out/ambush.gif`` (and ``ambush.mp4`` where
    ffmpeg is present), a frame every ``every`` ticks; the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    end = int(trace.end_tick[b]) + 1
    frames = sorted({*range(0, end, every), end - 1})  # the last tick always
    fig, (wide, near) = plt.subplots(1, 2, figsize=(10.0, 5.0), dpi=80)
    title = f"scenario {world.scenario!r}" + (f", {label}" if label else "")
    draw = _Frame(world, trace, b, wide, near)

    def update(tick: int) -> list[Artist]:
        fig.suptitle(f"{title}: t = {tick * trace.dt_s:5.1f} s")
        return draw(tick)

    movie = FuncAnimation(fig, update, frames=frames, blit=False)
    paths = [out / "ambush.gif"]
    movie.save(paths[0], writer=PillowWriter(fps=FPS))
    if shutil.which("ffmpeg") is not None:
        paths.append(out / "ambush.mp4")
        movie.save(paths[1], writer=FFMpegWriter(fps=FPS))
    plt.close(fig)
    return paths


#: The key of what each mark is (the colours are the decoys').
_KEY = [Line2D([], [], color="k", marker="s", ls="-", label="HVA"),
        Patch(color="tab:green", alpha=0.3, label="honeypot"),
        Line2D([], [], color="grey", marker="^", ls="-", label="FT"),
        Line2D([], [], color="grey", marker="o", ls="--", label="decoy"),
        Line2D([], [], color="grey", marker="D", ls="-.", label="attacker"),
        Patch(color="grey", alpha=0.3, label="range gate (±λ)")]


def _square(ax: Axes, lo: np.ndarray, hi: np.ndarray) -> None:
    """Show the box ``lo``–``hi`` on equal axes, widened to a square."""
    centre, half = (lo + hi) / 2, float(max(hi - lo)) / 2
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal", adjustable="box")
    ax.xaxis.set_major_locator(MaxNLocator(5))


class _Frame:
    """Draws one tick of an episode on the two axes (cleared each frame)."""

    def __init__(self, world: WorldParams, trace: Trace, b: int, wide: Axes, near: Axes):
        self.world, self.trace, self.b = world, trace, b
        self.wide, self.near = wide, near
        self.colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        end = int(trace.end_tick[b]) + 1
        pts = np.concatenate([trace.attacker[:end, b].reshape(-1, 2),
                              trace.ship[:end, b], trace.honeypot[:end, b]])
        self.lo, self.hi = pts.min(axis=0) - 500.0, pts.max(axis=0) + 500.0

    def __call__(self, tick: int) -> list[Artist]:
        t, b, world = self.trace, self.b, self.world
        for ax in (self.wide, self.near):
            ax.clear()
            ax.plot(*t.ship[:tick + 1, b].T, "k-", lw=1.5)
            ax.plot(*t.ship[tick, b], "ks", ms=6)
            ax.add_patch(Circle(tuple(t.honeypot[tick, b]), world.honeypot_diameter_m / 2,
                                color="tab:green", alpha=0.3))
            for i in range(t.ft.shape[2]):
                self._triple(ax, tick, i)
            ax.set_xlabel("East (m)")
            ax.set_ylabel("North (m)")
            ax.grid(alpha=0.3)
        self._gates(tick)
        _square(self.wide, self.lo, self.hi)
        self.wide.set_title("whole engagement")
        near = np.concatenate([t.ship[tick, b][None], t.honeypot[tick, b][None],
                               t.ft[tick, b]])
        _square(self.near, near.min(axis=0) - NEAR_MARGIN_M, near.max(axis=0) + NEAR_MARGIN_M)
        self.near.set_title("around the HVA: FTs, decoys, range gates")
        self.near.legend(handles=_KEY, loc="upper right", fontsize=6)
        return []

    def _triple(self, ax: Axes, tick: int, i: int) -> None:
        """FT, decoy and attacker ``i``: their trails so far and where they are."""
        t, b, c = self.trace, self.b, self.colours[i % len(self.colours)]
        for series, style, marker in ((t.ft, "-", "^"), (t.decoy, "--", "o"),
                                      (t.attacker, "-.", "D")):
            ax.plot(*series[:tick + 1, b, i].T, style, color=c, lw=0.8)
            ax.plot(*series[tick, b, i], marker, color=c, ms=5)

    def _gates(self, tick: int) -> None:
        """The range gate of each attacker whose field of view holds the HVA (where it binds
        the FT): ranges within ``gate_m`` of the HVA's, drawn across it."""
        t, b = self.trace, self.b
        ship = t.ship[tick, b]
        for i in np.flatnonzero(t.in_fov[tick, b]):
            attacker = t.attacker[tick, b, i]
            rx, ry = ship - attacker
            radius = math.hypot(rx, ry)
            if radius <= self.world.gate_m:
                continue
            bearing = math.degrees(math.atan2(ry, rx))
            colour = self.colours[i % len(self.colours)]
            for ax in (self.wide, self.near):
                ax.add_patch(Wedge(tuple(attacker), radius + self.world.gate_m,
                                   bearing - GATE_ARC_DEG, bearing + GATE_ARC_DEG,
                                   width=2 * self.world.gate_m, color=colour, alpha=0.15))
