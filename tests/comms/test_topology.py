"""Topologies: degrees, symmetry, seeding, and edge lists with clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from comms.topology import EdgeListError, TopologyParams, builtin, parse_edge_list


def _adj(name: str, n: int, **kw: object) -> np.ndarray:
    return builtin(TopologyParams.model_validate({"name": name, **kw}), n)


@pytest.mark.parametrize(
    ("name", "n", "degrees"),
    [("complete", 5, [4] * 5), ("ring", 5, [2] * 5), ("line", 4, [1, 2, 2, 1]),
     ("star", 4, [3, 1, 1, 1]), ("grid", 6, [2, 3, 2, 2, 3, 2]), ("k_regular", 8, [4] * 8)],
)
def test_degrees(name: str, n: int, degrees: list[int]) -> None:
    adj = _adj(name, n, k=4)
    assert adj.sum(axis=1).tolist() == degrees
    assert not adj.diagonal().any()
    assert np.array_equal(adj, adj.T)


def test_erdos_renyi_is_seeded_and_directed_on_request() -> None:
    a = _adj("erdos_renyi", 30, p=0.3, seed=4)
    b = _adj("erdos_renyi", 30, p=0.3, seed=4)
    c = _adj("erdos_renyi", 30, p=0.3, seed=5)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.array_equal(a, a.T)
    assert 0.2 < a.sum() / (30 * 29) < 0.4
    d = _adj("erdos_renyi", 30, p=0.3, seed=4, directed=True)
    assert not np.array_equal(d, d.T)


def test_edge_list_with_settings() -> None:
    text = "# a line\n0 1 drop_p=0.5\n1 2\n\n2 3 latency_ticks=2  # slow\n"
    adj, settings = parse_edge_list(text, 4, directed=False)
    assert adj.sum() == 6 and adj[1, 0] and adj[3, 2]
    assert settings[(0, 1)] == {"drop_p": 0.5} and settings[(1, 0)] == {"drop_p": 0.5}
    adj, _ = parse_edge_list("0 1\n", 2, directed=True)
    assert adj[0, 1] and not adj[1, 0]


@pytest.mark.parametrize(
    ("text", "match"),
    [("0 4\n", r"edges>:1: unknown agent 4 \(the run has 4: 0\.\.3\)"),
     ("0 1\n2 2\n", r":2: self-loop 2 2"),
     ("0 1 x\n", r":1: expected 'i j \[key=value \.\.\.\]'"),
     ("0 1 drop_p=lots\n", r":1: drop_p='lots' is not a number"),
     ("0 1\n1 2 dorp_p=0.1\n", r":2: unknown link setting 'dorp_p' \(known: .*drop_p")],
)
def test_edge_list_errors_name_the_line(text: str, match: str) -> None:
    with pytest.raises(EdgeListError, match=match):
        parse_edge_list(text, 4, directed=False)


def test_file_topology_needs_a_file() -> None:
    with pytest.raises(ValueError, match="needs `file"):
        TopologyParams(name="file")
