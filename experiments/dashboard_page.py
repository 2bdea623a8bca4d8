"""The page of ``decoynet dashboard``: Bokeh figures fed by a :class:`~experiments.dashboard.
Follower`, and the Bokeh server that serves them (on the caller's event loop).

Each open page redraws every :data:`~experiments.dashboard.REFRESH_S` from the follower's
samples: the series are streamed (only what is new goes to the browser), the link pictures
and the scene's points and trails replaced. Its models have names (``status``,
``events``, ``plan``, ``links``, ``ages``, ``report:<key>``, ``values``) that a test or a
script can read in the browser through ``Bokeh.documents[0].get_model_by_name``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from bokeh.application import Application
from bokeh.application.handlers.function import FunctionHandler
from bokeh.document import Document
from bokeh.layouts import column, row
from bokeh.models import ColumnDataSource, LinearColorMapper, Range1d
from bokeh.models.annotations import ColorBar
from bokeh.models.widgets import Div
from bokeh.palettes import Category10_10, Category20_20, Viridis256
from bokeh.plotting import figure
from bokeh.server.server import Server

from experiments.dashboard import (
    HISTORY,
    REFRESH_S,
    Followed,
    Follower,
    Sample,
    age_matrix,
    loss_matrix,
)
from experiments.scenarios import Scene

#: What a page redraws less often than every update, to stay smooth on a small machine
#: (each redraw of a figure costs the browser some 6 ms of a core): the status and the
#: scene's points every update, the series, the trails and the link pictures every
#: SLOW_EVERY (twice a second); a trail point every TRAIL_EVERY ticks, TRAIL kept a member.
SLOW_EVERY = 5
TRAIL_EVERY = 5
TRAIL = 400
#: The most lines a series figure names in a legend (a legend of many entries costs the
#: browser more to draw than the lines: N = 16 stalled a page).
LEGEND_MAX = 8
#: The markers of the scene's point sets, in their order.
MARKERS = ("square", "circle", "triangle", "diamond", "inverted_triangle", "hex")
#: Addresses a page is served on without asking: the browser's origin is one of these.
LOOPBACK = ("127.0.0.1", "localhost", "::1")


def start_server(follower: Follower, host: str, port: int) -> Server:
    """Serve the page of ``follower`` at ``http://host:port/`` on the running event loop."""
    from bokeh.core.validation import silence
    from bokeh.core.validation.warnings import EMPTY_LAYOUT, MISSING_RENDERERS
    from tornado.ioloop import IOLoop

    silence(EMPTY_LAYOUT, True)  # the page's figures are made as the run's data arrives
    silence(MISSING_RENDERERS, True)
    app = Application(FunctionHandler(lambda doc: Page(follower, doc).attach()))
    origins = ([f"{h}:{port}" for h in LOOPBACK if h != "::1"] if host in LOOPBACK
               else ["*"])  # any address: the page is read-only
    server = Server({"/": app}, io_loop=IOLoop.current(), address=host, port=port,
                    allow_websocket_origin=origins)
    server.start()
    return server


def _set(model: Any, attribute: str, value: object) -> None:
    """Set a model's attribute only when it changes (each change is a message and a
    redraw in every open page)."""
    if getattr(model, attribute) != value:
        setattr(model, attribute, value)


def _text_figure(name: str, width: int, height: int) -> tuple[Any, ColumnDataSource]:
    """Lines of text drawn on a canvas: new text repaints one canvas, where a ``Div``'s
    new text lays the whole page out again (a quarter of a core at 10 updates a second)."""
    source = ColumnDataSource({"y": [0], "line": ["waiting for a run…"]})
    fig = figure(name=name, width=width, height=height, toolbar_location=None,
                 x_range=Range1d(start=0, end=1), y_range=Range1d(start=7.5, end=-0.5),
                 min_border=0)
    fig.axis.visible = False
    fig.grid.visible = False
    fig.outline_line_color = None
    fig.text(x=0.005, y="y", text="line", source=source, text_font_size="10pt",
             text_baseline="middle")
    return fig, source


def _colour(i: int) -> str:
    return str(Category20_20[i % 20] if i >= 10 else Category10_10[i])


def _matrix_figure(name: str, title: str, x_label: str, y_label: str, high: float
                   ) -> tuple[Any, ColumnDataSource, LinearColorMapper]:
    source = ColumnDataSource({"image": [np.full((1, 1), np.nan)], "dw": [1], "dh": [1]})
    mapper = LinearColorMapper(palette=Viridis256, low=0.0, high=high, nan_color="#eeeeee")
    fig = figure(name=name, title=title, width=330, height=300, x_axis_label=x_label,
                 y_axis_label=y_label, tools="hover", match_aspect=True)
    image = fig.image(image="image", x=-0.5, y=-0.5, dw="dw", dh="dh", source=source)
    image.glyph.color_mapper = mapper
    fig.add_layout(ColorBar(color_mapper=mapper, width=8), "right")
    return fig, source, mapper


class Page:
    """One browser page: its figures, and what of the follower it has drawn."""

    def __init__(self, follower: Follower, doc: Document) -> None:
        self.follower, self.doc = follower, doc
        self.status, self.status_lines = _text_figure("status", 1000, 130)
        self.events = Div(name="events", text="", width=1000, height=220)
        self.plan = figure(name="plan", title="scene", width=560, height=560,
                           match_aspect=True, x_axis_label="x (m)", y_axis_label="y (m)",
                           visible=False)  # until the scenario draws points
        self.links, self.loss_source, _ = _matrix_figure(
            "links", "loss so far on each link", "from agent", "to agent", 1.0)
        self.ages_fig, self.age_source, self.age_mapper = _matrix_figure(
            "ages", "age of what each agent heard (ticks)", "of agent", "agent", 10.0)
        self.series = row()
        self.layout = column(self.status, row(self.plan, column(self.links, self.ages_fig)),
                             self.series, Div(text="<b>events</b>"), self.events)
        self.seen: tuple[str, int] | None = None  # (run, episode) drawn
        self.seq = 0
        self.updates = 0
        self.agents = 0  # the agents the link pictures are drawn for
        self.trail_tick = -TRAIL_EVERY  # the tick of the trails' last point
        self.sources: dict[str, ColumnDataSource] = {}  # series by name
        # Rows collected for each series since the last flush: (title, columns).
        self.pending: dict[str, tuple[str, dict[str, Any]]] = {}
        self.points: dict[str, ColumnDataSource] = {}
        self.trails: dict[str, ColumnDataSource] = {}
        self.paths: dict[str, list[tuple[list[float], list[float]]]] = {}  # layer → members

    def attach(self) -> None:
        self.doc.title = "decoynet dashboard"
        self.doc.add_root(self.layout)
        self.doc.add_periodic_callback(self.update, int(REFRESH_S * 1000))
        self.update()

    def update(self) -> None:
        """Draw what the follower has of its current run that this page has not drawn."""
        run = self.follower.runs.get(self.follower.current or "")
        if run is None:
            return
        self.doc.hold("combine")  # every change of this update in one message, one repaint
        try:
            self._update(run)
        finally:
            self.doc.unhold()

    def _update(self, run: Followed) -> None:
        lines = run.status
        self.status_lines.data = {"y": list(range(len(lines))), "line": lines}
        _set(self.events, "text", "<br>".join(reversed(run.events)) or "none yet")
        new = [s for s in run.samples if s.seq > self.seq]
        for sample in new:
            if self.seen != (run.view.run, sample.episode):
                self._reset((run.view.run, sample.episode))
            self._collect(sample)
            self.seq = sample.seq
        if new and new[-1].scene is not None:
            self._draw_points(new[-1].scene)
        self.updates += 1
        slot = self.updates % SLOW_EVERY  # the slow redraws in turn, not all in one update
        if slot == 0:
            self._flush()
        elif slot == 2:
            self._draw_trails()
        elif slot == 4:
            self._draw_links(run)

    def _reset(self, seen: tuple[str, int]) -> None:
        """A new episode (or run): its series and trails start afresh."""
        self.seen = seen
        self.pending.clear()
        self.trail_tick = -TRAIL_EVERY
        self.paths.clear()
        for source in (*self.sources.values(), *self.trails.values()):
            source.data = {k: [] for k in source.data}

    def _collect(self, sample: Sample) -> None:
        """What ``sample`` adds to the series and the trails, until the next flush."""
        agents = sorted(sample.reports)
        for key in sorted({k for r in sample.reports.values() for k in r}):
            self._pend(f"report:{key}", key, sample.tick, {
                f"agent {i}": sample.reports[i].get(key, np.nan) for i in agents})
        scene = sample.scene
        if scene is None:
            return
        if scene.values:
            self._pend("values", "the scenario's values", sample.tick, dict(scene.values))
        if sample.tick >= self.trail_tick + TRAIL_EVERY:
            self.trail_tick = sample.tick
            for layer in scene.trails:
                paths = self.paths.setdefault(layer, [])
                for i, (x, y) in enumerate(scene.points[layer]):
                    if i == len(paths):
                        paths.append(([], []))
                    paths[i][0].append(x)
                    paths[i][1].append(y)
                    del paths[i][0][:-TRAIL], paths[i][1][:-TRAIL]

    def _pend(self, name: str, title: str, tick: int, values: dict[str, float]) -> None:
        rows = self.pending.setdefault(name, (title, {}))[1]
        if set(rows) - {"tick"} != set(values):  # new columns: a new figure
            self.pending[name] = (title, {})
            rows = self.pending[name][1]
        rows.setdefault("tick", []).append(tick)
        for k, v in values.items():
            rows.setdefault(k, []).append(v)

    def _flush(self) -> None:
        """Stream the series collected since they were last flushed."""
        for name in list(self.pending):
            title, rows = self.pending.pop(name)
            source = self.sources.get(name)
            if source is None or set(source.data) != set(rows):
                source = self._series(name, title, [c for c in rows if c != "tick"])
            source.stream(rows, rollover=HISTORY)

    def _draw_points(self, scene: Scene) -> None:
        for layer, members in scene.points.items():
            self._points(layer).data = {"x": [p[0] for p in members],
                                        "y": [p[1] for p in members]}

    def _series(self, name: str, title: str, columns: list[str]) -> ColumnDataSource:
        source = ColumnDataSource({"tick": [], **{c: [] for c in columns}})
        keyed = len(columns) <= LEGEND_MAX
        fig = figure(name=name, title=title if keyed else f"{title} (a line per agent)",
                     width=330, height=240, x_axis_label="tick")
        for i, c in enumerate(columns):
            if keyed:
                fig.line("tick", c, source=source, color=_colour(i), legend_label=c)
            else:
                fig.line("tick", c, source=source, color=_colour(i))
        if keyed:
            fig.legend.label_text_font_size = "7pt"
            fig.legend.location = "top_left"
        old = [f for f in self.series.children if getattr(f, "name", None) == name]
        self.series.children = [f for f in self.series.children if f not in old] + [fig]
        self.sources[name] = source
        return source

    def _points(self, layer: str) -> ColumnDataSource:
        if layer not in self.points:
            self.plan.visible = True
            source = ColumnDataSource({"x": [], "y": []})
            k = len(self.points)
            self.plan.scatter("x", "y", source=source, size=11, color=_colour(k),
                              legend_label=layer, marker=MARKERS[k % len(MARKERS)])
            self.plan.legend.location = "bottom_right"
            self.plan.legend.background_fill_alpha = 0.6
            self.points[layer] = source
        return self.points[layer]

    def _draw_trails(self) -> None:
        """Each member's trail, one line each (lines cost a browser far less than as many
        markers)."""
        for layer, paths in self.paths.items():
            if layer not in self.trails:
                self.trails[layer] = ColumnDataSource({"xs": [], "ys": []})
                self.plan.multi_line("xs", "ys", source=self.trails[layer], alpha=0.6,
                                     color=_colour(list(self.points).index(layer)),
                                     level="underlay")
            self.trails[layer].data = {"xs": [list(x) for x, _ in paths],
                                       "ys": [list(y) for _, y in paths]}

    def _draw_links(self, run: Followed) -> None:
        """The N × N pictures: loss so far, and the ages of what each agent heard."""
        loss, ages = loss_matrix(run.view), age_matrix(run.view)
        n = len(loss)
        if n == 0:
            return
        if n != self.agents:  # ticks at the agents, not between them
            self.agents = n
            for fig in (self.links, self.ages_fig):
                fig.xaxis.ticker = fig.yaxis.ticker = list(range(n))
        for source, image in ((self.loss_source, loss), (self.age_source, ages)):
            if not np.array_equal(source.data["image"][0], image, equal_nan=True):
                source.data = {"image": [image], "dw": [n], "dh": [n]}
        finite = ages[np.isfinite(ages)]
        _set(self.age_mapper, "high", float(max(10.0, finite.max())) if finite.size else 10.0)
