"""The ``decoynet`` command line."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from experiments.config import SCHEMES, ExperimentConfig, load_config
from experiments.errors import ExperimentError

log = logging.getLogger(__name__)

DESCRIPTION = """\
decoynet: cooperative UAV decoys that learn by regret matching to lure networked
attackers into a honeypot (Nguyen et al., IEEE Access 2019), in process or as separate
processes over Zenoh.

Quick start:  decoynet table           Table 1 over 100 seeds, beside the paper
              decoynet figures         Figures 3-9 as PNG + the series as CSV
              decoynet config          the default configuration, as TOML
"""


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, metavar="FILE.toml",
                   help="experiment config (TOML); see `decoynet config` for every field")
    p.add_argument("--scenario", choices=["behind", "front", "curved"],
                   help="override world.scenario")
    p.add_argument("--bearing", type=float, metavar="DEG",
                   help="override world.attack_bearing_deg (compass bearing of the attack)")
    p.add_argument("--agents", type=int, metavar="N", help="override world.n_agents")


def _config_from(args: argparse.Namespace) -> ExperimentConfig:
    overrides: dict[str, Any] = {}
    if getattr(args, "scenario", None):
        overrides["world.scenario"] = args.scenario
    if getattr(args, "bearing", None) is not None:
        overrides["world.attack_bearing_deg"] = args.bearing
    if getattr(args, "agents", None) is not None:
        overrides["world.n_agents"] = args.agents
    if getattr(args, "seed", None) is not None:
        overrides["seed"] = args.seed
    if getattr(args, "episodes", None) is not None:
        overrides["episodes"] = args.episodes
    return load_config(getattr(args, "config", None), overrides)


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog="decoynet", description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("table", help="reproduce Table 1 (three schemes over many seeds)",
                       description="Run the three schemes of Table 1 in process, vectorised "
                       "over seeds, and print mean ± std beside the paper's values.")
    _add_config_args(p)
    p.add_argument("--seeds", type=_positive, default=100, help="number of seeds (default 100)")
    p.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--scheme", action="append", choices=list(SCHEMES),
                   help="run only this scheme (repeatable); default all three")
    p.add_argument("--json", type=Path, metavar="PATH", help="write the table as JSON")

    p = sub.add_parser("figures", help="write the paper's Figures 3-9 (PNG) and series (CSV)",
                       description="Run one seed of one scheme and write the trajectories, "
                       "FT separation, range gate, miss distance, reward and regret plots.")
    _add_config_args(p)
    p.add_argument("--seed", type=int, default=0, help="seed of the episode (default 0)")
    p.add_argument("--scheme", choices=list(SCHEMES), default="rm_rho_0.95",
                   help="learning scheme (default rm_rho_0.95)")
    p.add_argument("--out", type=Path, default=Path("figures"), help="output folder")

    p = sub.add_parser("config", help="print the resolved configuration as TOML",
                       description="Print every configuration field with its value: a "
                       "starting point for --config FILE.toml.")
    _add_config_args(p)
    p.add_argument("--seed", type=int, help="override seed")
    p.add_argument("--episodes", type=_positive, help="override episodes")

    p = sub.add_parser("bench", help="benchmark the engine; print figures and write JSON",
                       description="Measure the in-process engine (agent-steps per second, "
                       "wall time of Table 1 at 100 seeds).")
    p.add_argument("--seeds", type=_positive, default=100, help="seeds for the table timing")
    p.add_argument("--json", type=Path, metavar="PATH", help="write the figures as JSON")
    return parser


def _cmd_table(args: argparse.Namespace) -> int:
    from experiments.records import write_json
    from experiments.table import compute_table, format_table

    cfg = _config_from(args)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    schemes = args.scheme or list(SCHEMES)

    def progress(name: str, wall_s: float) -> None:
        print(f"  {name}: {len(seeds)} seeds in {wall_s:.2f} s", file=sys.stderr)

    table = compute_table(cfg, seeds, schemes, progress)
    print(format_table(table))
    if args.json:
        write_json(args.json, table)
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


def _cmd_figures(args: argparse.Namespace) -> int:
    from experiments.figures import write_figures
    from experiments.inprocess import run_inprocess

    cfg = _config_from(args).with_scheme(args.scheme)
    trace = run_inprocess(cfg.world, cfg.learner, [args.seed])
    for path in write_figures(cfg.world, trace, args.out):
        print(path)
    return 0


def _cmd_config(args: argparse.Namespace) -> int:
    from experiments.toml_out import to_toml

    print(to_toml(_config_from(args).model_dump(mode="json")), end="")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from experiments.bench import format_bench, run_bench
    from experiments.records import write_json

    result = run_bench(seeds=args.seeds)
    print(format_bench(result))
    if args.json:
        write_json(args.json, result)
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


COMMANDS = {
    "table": _cmd_table,
    "figures": _cmd_figures,
    "config": _cmd_config,
    "bench": _cmd_bench,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``decoynet``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * args.verbose,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    try:
        return COMMANDS[args.command](args)
    except ExperimentError as exc:
        print(f"decoynet {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"decoynet {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
