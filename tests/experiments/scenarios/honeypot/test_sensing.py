"""Noisy sensing: what each decoy senses of the HVA and of its attacker, with Gaussian
noise of the configured σ, drawn from the episode's seed; the world moves on the truth."""

from __future__ import annotations

import math

import numpy as np

from experiments.scenarios.honeypot import sensing
from experiments.scenarios.honeypot.world import HoneypotWorld
from experiments.scenarios.honeypot.world_params import WorldParams

NOISY = WorldParams(sensing_sigma_m=20.0, sensing_sigma_deg=0.5)


def _errors(world: HoneypotWorld, ticks: int) -> dict[str, list[float]]:
    """What decoy 0..N-1 sensed minus the truth, over ``ticks`` ticks of the episode."""
    out: dict[str, list[float]] = {k: [] for k in ("ship", "attacker", "gamma", "los", "ft")}
    for _ in range(ticks):
        s = world.state
        for i in range(world.n_agents):
            obs = world.observe(i)
            out["ship"] += list(obs["ship"] - s.ship[0])
            out["attacker"] += list(obs["attacker"] - s.attacker[0, i])
            out["gamma"].append(obs["gamma"] - float(s.gamma[0, i]))
            out["los"].append(obs["los"] - float(s.los[0, i]))
            out["ft"] += list(obs["ft"] - s.ft[0, i])
        world.step([None] * world.n_agents)
    return out


def test_exact_sensing_is_the_papers() -> None:
    world = HoneypotWorld(WorldParams())
    world.reset(3)
    assert sensing.draws(world.params, np.random.SeedSequence(3)) is None
    errors = _errors(world, 50)
    assert all(not np.any(v) for v in errors.values())


def test_noise_has_the_configured_spread_and_spares_the_ft() -> None:
    world = HoneypotWorld(NOISY)
    world.reset(3)
    errors = _errors(world, 200)  # 800 draws of each angle, 1600 of each coordinate
    for name, sigma in (("ship", 20.0), ("attacker", 20.0), ("gamma", math.radians(0.5)),
                        ("los", math.radians(0.5))):
        spread = float(np.std(errors[name]))
        assert 0.9 * sigma < spread < 1.1 * sigma, name  # 5 standard errors and more
        assert abs(float(np.mean(errors[name]))) < 0.15 * sigma, name
    assert not np.any(errors["ft"])  # its own FT a decoy knows exactly
    assert np.array_equal(world.observe(0)["honeypot"], world.state.honeypot[0])


def test_each_decoy_senses_the_hva_with_its_own_noise_the_same_for_a_seed() -> None:
    world = HoneypotWorld(NOISY)
    world.reset(8)
    ships = [world.observe(i)["ship"] for i in range(4)]
    assert len({tuple(s) for s in ships}) == 4
    world.reset(8)
    assert np.array_equal(world.observe(2)["ship"], ships[2])
    world.reset(9)
    assert not np.array_equal(world.observe(2)["ship"], ships[2])


def test_the_world_moves_on_the_truth() -> None:
    exact, noisy = HoneypotWorld(WorldParams()), HoneypotWorld(NOISY)
    for w in (exact, noisy):
        w.reset(1)
        for _ in range(30):
            w.step([{"heading": 4}] * 4)
    for k, v in exact.record().items():
        assert np.array_equal(v, noisy.record()[k]), k
