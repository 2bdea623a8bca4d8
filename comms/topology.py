"""Communication topologies of the agent-to-agent network, as adjacency matrices.

``adjacency(...)[i, j]`` is True when agent i's messages reach agent j (the directed link
i → j). The paper assumes the complete undirected graph (its Remark 3); every other
topology here is ours. Range-limited links are decided per tick from positions by
:func:`in_range`.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from comms.errors import DecoynetError
from comms.links import LinkParams

Adjacency = NDArray[np.bool_]
TopologyName = Literal[
    "complete", "ring", "line", "star", "grid", "k_regular", "erdos_renyi", "range", "file"
]


class TopologyParams(BaseModel):
    """Which agent-to-agent links exist.

    Attributes:
        name: ``complete`` (the paper's), ``ring``, ``line``, ``star`` (hub 0), ``grid``
            (rows × columns, row-major), ``k_regular`` (each agent linked to its ``k``
            nearest indices on a ring), ``erdos_renyi`` (G(n, p), seeded), ``range``
            (links between agents within ``radius_m`` of each other, recomputed every
            tick), or ``file`` (an edge list).
        directed: for the random and file graphs, whether edges are one-way.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: TopologyName = "complete"
    directed: bool = False
    k: int = Field(2, ge=1, description="k_regular: neighbours per agent (even: k/2 a side)")
    p: float = Field(0.5, ge=0.0, le=1.0, description="erdos_renyi: edge probability")
    seed: int | None = Field(None, description="erdos_renyi: graph seed (None: the run's)")
    columns: int | None = Field(None, ge=1, description="grid: columns (None: ≈√N)")
    radius_m: float = Field(200.0, gt=0.0, description="range: communication radius")
    file: Path | None = Field(None, description="file: an edge list, `i j [key=value ...]`")
    edges: str | None = Field(None, description="file: the edge list itself, inline")

    @model_validator(mode="after")
    def _needs_file(self) -> TopologyParams:
        if self.name == "file" and self.file is None and self.edges is None:
            raise ValueError("topology 'file' needs `file = \"edges.txt\"` (or `edges`)")
        return self

    def inlined(self) -> TopologyParams:
        """This topology with an edge-list file read in, for agents on other machines."""
        if self.name != "file" or self.edges is not None or self.file is None:
            return self
        try:
            text = self.file.read_text(encoding="utf-8")
        except OSError as exc:
            raise EdgeListError(f"cannot read edge list {self.file}: {exc}") from exc
        return self.model_copy(update={"edges": text})


class EdgeListError(DecoynetError, ValueError):
    """An edge list that cannot be used; the message names the line."""


def _symmetric(adj: Adjacency) -> Adjacency:
    result: Adjacency = adj | adj.T
    return result


def builtin(params: TopologyParams, n: int, seed: int = 0) -> Adjacency:
    """The adjacency of a built-in topology for ``n`` agents (``range``: all links)."""
    adj = np.zeros((n, n), dtype=bool)
    idx = np.arange(n)
    name = params.name
    if name in ("complete", "range"):
        adj[:] = True
    elif name == "ring" and n > 1:
        adj[idx, (idx + 1) % n] = True
        adj = _symmetric(adj)
    elif name == "line" and n > 1:
        adj[idx[:-1], idx[1:]] = True
        adj = _symmetric(adj)
    elif name == "star" and n > 1:
        adj[0, 1:] = True
        adj = _symmetric(adj)
    elif name == "grid":
        cols = params.columns or max(1, math.ceil(math.sqrt(n)))
        r, c = idx // cols, idx % cols
        right = (c[:-1] + 1 < cols) & (idx[1:] < n) & (r[:-1] == r[1:])
        adj[idx[:-1][right], idx[1:][right]] = True
        below = idx + cols < n
        adj[idx[below], (idx + cols)[below]] = True
        adj = _symmetric(adj)
    elif name == "k_regular":
        if params.k >= n:
            adj[:] = True
        else:
            for d in range(1, params.k // 2 + 1):
                adj[idx, (idx + d) % n] = True
            if params.k % 2:
                adj[idx, (idx + n // 2) % n] = True
            adj = _symmetric(adj)
    elif name == "erdos_renyi":
        rng = np.random.default_rng(params.seed if params.seed is not None else seed)
        draw = rng.random((n, n)) < params.p
        adj = draw if params.directed else _symmetric(np.triu(draw, 1))
    np.fill_diagonal(adj, False)
    return adj


_LINE = re.compile(r"^\s*(\d+)\s+(\d+)((?:\s+[a-z_]+=\S+)*)\s*$")


def parse_edge_list(
    text: str, n: int, directed: bool, source: str = "<edges>"
) -> tuple[Adjacency, dict[tuple[int, int], dict[str, Any]]]:
    """Parse ``i j [key=value ...]`` lines (``#`` comments) into an adjacency and settings.

    Raises:
        EdgeListError: naming the line, for malformed lines, unknown agents, self-loops,
            unknown link settings.
    """
    adj = np.zeros((n, n), dtype=bool)
    settings: dict[tuple[int, int], dict[str, Any]] = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0]
        if not line.strip():
            continue
        m = _LINE.match(line)
        if m is None:
            raise EdgeListError(f"{source}:{lineno}: expected 'i j [key=value ...]', got "
                                f"{raw.strip()!r}")
        i, j = int(m.group(1)), int(m.group(2))
        for a in (i, j):
            if a >= n:
                raise EdgeListError(f"{source}:{lineno}: unknown agent {a} (the run has "
                                    f"{n}: 0..{n - 1})")
        if i == j:
            raise EdgeListError(f"{source}:{lineno}: self-loop {i} {j}")
        extra: dict[str, Any] = {}
        for item in m.group(3).split():
            key, _, value = item.partition("=")
            if key not in LinkParams.model_fields:
                raise EdgeListError(f"{source}:{lineno}: unknown link setting {key!r} (known: "
                                    f"{', '.join(sorted(LinkParams.model_fields))})")
            try:
                extra[key] = float(value)
            except ValueError as exc:
                raise EdgeListError(f"{source}:{lineno}: {key}={value!r} is not a number"
                                    ) from exc
        pairs = [(i, j)] if directed else [(i, j), (j, i)]
        for a, b in pairs:
            adj[a, b] = True
            if extra:
                settings[(a, b)] = extra
    return adj, settings


def adjacency(
    params: TopologyParams, n: int, seed: int = 0
) -> tuple[Adjacency, dict[tuple[int, int], dict[str, Any]]]:
    """The adjacency of ``params`` for ``n`` agents, and per-link settings from a file."""
    if params.name == "file":
        inline = params.inlined()
        assert inline.edges is not None
        return parse_edge_list(inline.edges, n, params.directed, str(params.file or "edges"))
    return builtin(params, n, seed), {}


def in_range(a: NDArray[np.float64], b: NDArray[np.float64], radius_m: float) -> bool:
    """Whether two agent positions are within ``radius_m``."""
    return bool(math.hypot(float(a[0] - b[0]), float(a[1] - b[1])) <= radius_m)
