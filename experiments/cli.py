"""The ``decoynet`` command line."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, get_args

from comms.session import use_one_thread_runtime

# The command line is a process's entry point: its Zenoh runtime is set here, before zenoh
# is first imported, and every process it starts inherits it.
use_one_thread_runtime()

from comms import loop as event_loop  # noqa: E402
from comms.errors import DecoynetError, ScenarioFailed  # noqa: E402
from comms.loop import EventLoop  # noqa: E402
from comms.session import Mode  # noqa: E402
from comms.topology import TopologyName  # noqa: E402
from experiments.config import ExperimentConfig, load_config  # noqa: E402
from experiments.errors import ExperimentError  # noqa: E402
from experiments.executors import ExecutorName  # noqa: E402
from experiments.native import stale  # noqa: E402
from experiments.processes import SCENARIO_EXIT, ChildFailed, RestartPolicy  # noqa: E402

log = logging.getLogger(__name__)

DESCRIPTION = """\
decoynet: cooperative UAV decoys that learn by regret matching to lure networked
attackers into a honeypot (Nguyen et al., IEEE Access 2019), in process or as separate
processes over Zenoh.

Quick start:  decoynet run             world + 4 decoy processes over Zenoh, metrics
              decoynet table           Table 1 over 100 seeds, beside the paper
              decoynet figures         Figures 3-9 as PNG + the series as CSV
              decoynet config          the default configuration, as TOML
"""


def _add_zenoh_args(p: argparse.ArgumentParser, mode: str | None) -> None:
    g = p.add_argument_group("Zenoh session")
    g.add_argument("--mode", choices=get_args(Mode), default=mode,
                   help=f"session mode (default {mode})" if mode else
                   "session mode (default: client of the endpoint given with --connect; "
                   "peer when --listen is given too, linking to the other decoys directly)")
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to connect to, e.g. tcp/192.0.2.1:7447 (repeatable)")
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    g.add_argument("--multicast-scouting", action=argparse.BooleanOptionalAction,
                   default=False, help="discover peers by UDP multicast (default off)")
    g.add_argument("--zenoh-config", type=Path, metavar="FILE.json5",
                   help="a Zenoh config file, applied before the flags above")


def _session_from(args: argparse.Namespace) -> Any:
    from pydantic import ValidationError

    from comms.session import SessionConfig

    try:
        mode = args.mode or ("peer" if args.listen else "client")
        return SessionConfig(
            mode=mode, listen=tuple(args.listen), connect=tuple(args.connect),
            multicast_scouting=args.multicast_scouting, config_file=args.zenoh_config,
        )
    except ValidationError as exc:
        from experiments.config import format_validation_error

        raise ExperimentError(format_validation_error(
            exc, "the Zenoh flags", {"listen": "--listen", "connect": "--connect",
                                     "mode": "--mode"})) from exc


def _add_network_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("agent-to-agent network (every link; see [network] in the config)")
    g.add_argument("--topology", choices=get_args(TopologyName),
                   help="communication topology (default complete, the paper's; file: the "
                   "edge list given with --edges)")
    g.add_argument("--edges", type=Path, metavar="FILE",
                   help="an edge list, one link a line: 'i j [key=value ...]' with any of a "
                   "link's fault settings (implies --topology file)")
    g.add_argument("--drop", type=float, metavar="P", help="independent loss probability")
    g.add_argument("--latency-ticks", type=int, metavar="K", help="lock-step delay in ticks")
    g.add_argument("--latency-ms", type=float, metavar="MS", help="real-time delay")
    g.add_argument("--jitter-ms", type=float, metavar="MS", help="real-time jitter")
    g.add_argument("--gilbert-elliott", metavar="p,r,1-h,1-k",
                   help="bursty loss, as netem's gemodel (fractions)")
    g.add_argument("--relay", action="store_true", help="decoys relay what they heard")
    g.add_argument("--dead-reckoning", action="store_true",
                   help="honeypot: extrapolate silent peers along their last heading "
                   "(learner.peer_estimate)")


#: The config field each value flag sets (the flags of the networked runs).
FLAG_FIELDS = {
    "--scenario": "scenario", "--agents": "world.n_agents", "--seed": "seed",
    "--episodes": "episodes", "--speed": "runtime.speed",
    "--deadline": "runtime.action_deadline_s", "--topology": "network.topology.name",
    "--edges": "network.topology.file",
    "--drop": "network.faults.default.drop_p",
    "--latency-ticks": "network.faults.default.latency_ticks",
    "--latency-ms": "network.faults.default.latency_ms",
    "--jitter-ms": "network.faults.default.jitter_ms",
}


def _flag_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The config fields the value flags given set (see :data:`FLAG_FIELDS`)."""
    out: dict[str, Any] = {}
    for flag, field in FLAG_FIELDS.items():
        value = getattr(args, flag.removeprefix("--").replace("-", "_"), None)
        if value is not None:
            out[field] = value
    return out


def _network_overrides(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    ge = getattr(args, "gilbert_elliott", None)
    if ge:
        try:
            values = [float(x) for x in ge.split(",")]
        except ValueError as exc:
            raise ExperimentError(f"--gilbert-elliott takes four numbers p,r,1-h,1-k; got "
                                  f"{ge!r}") from exc
        if len(values) != 4:
            raise ExperimentError(f"--gilbert-elliott takes four numbers p,r,1-h,1-k; got "
                                  f"{ge!r}")
        out["network.faults.default.gilbert_elliott"] = values
    if getattr(args, "edges", None) is not None and getattr(args, "topology", None) is None:
        out["network.topology.name"] = "file"
    if getattr(args, "relay", False):
        out["network.relay"] = True
    if getattr(args, "dead_reckoning", False):
        out["learner.peer_estimate"] = "dead_reckoning"
    return out


def _add_runtime_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("pacing")
    g.add_argument("--realtime", action="store_true",
                   help="tick on the wall clock (Δt / speed) instead of lock-step")
    g.add_argument("--speed", type=float, metavar="X", help="real-time speed-up (default 1)")
    g.add_argument("--deadline", type=float, metavar="S",
                   help="lock-step: seconds the world waits for actions (default 1)")


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, metavar="FILE.toml",
                   help="experiment config (TOML); see `decoynet config` for every field")
    p.add_argument("--scenario", metavar="NAME",
                   help="the scenario: honeypot (default), matrix, pettingzoo, or "
                   "package.module:attribute naming your own")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="set any config field, e.g. --set world.scenario=front or --set "
                   "learner.rho=0.95 (VALUE as in TOML; repeatable)")
    p.add_argument("--agents", type=int, metavar="N",
                   help="override world.n_agents (in a world that has it)")


def _set_overrides(pairs: Sequence[str]) -> dict[str, Any]:
    """``--set FIELD=VALUE`` pairs as dotted overrides, each VALUE read as TOML (a bare
    word as text)."""
    import tomllib

    out: dict[str, Any] = {}
    for pair in pairs:
        field, eq, text = pair.partition("=")
        if not eq or not field.strip():
            raise ExperimentError(f"--set takes FIELD=VALUE, got {pair!r}")
        try:
            value: Any = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        out[field.strip()] = value
    return out


def _config_from(args: argparse.Namespace) -> ExperimentConfig:
    overrides = _flag_overrides(args)
    if getattr(args, "realtime", False):
        overrides["runtime.realtime"] = True
    overrides.update(_network_overrides(args))
    flags = {field: flag for flag, field in FLAG_FIELDS.items() if field in overrides}
    flags["network.faults.default.gilbert_elliott"] = "--gilbert-elliott"
    sets = _set_overrides(getattr(args, "set", []))
    overrides.update(sets)
    flags.update({field: f"--set {field}" for field in sets})
    return load_config(getattr(args, "config", None), overrides, flags)


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _add_experiment_args(p: argparse.ArgumentParser) -> None:
    """The flags of a networked run: config, pacing, network, seed and episodes."""
    _add_config_args(p)
    _add_runtime_args(p)
    _add_network_args(p)
    p.add_argument("--seed", type=int, help="root seed (episode e uses seed + e)")
    p.add_argument("--episodes", type=_positive, help="number of episodes")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog="decoynet", description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    parser.add_argument("--event-loop", choices=get_args(EventLoop), default=None,
                        help="event loop of this process and its children (default uvloop, but "
                        "asyncio for a world that paces real time; or $DECOYNET_EVENT_LOOP; "
                        "uvloop: a faster message bridge, coarser timers)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="run the world and N decoy processes over Zenoh",
                       description="Launch the world and one process per decoy (or several "
                       "decoys per process), connected over Zenoh on this machine; write a "
                       "run directory with the config, trace, metrics and processes.json.")
    _add_experiment_args(p)
    p.add_argument("--out", type=Path, help="run directory (default runs/<run id>)")
    p.add_argument("--json", type=Path, metavar="PATH", help="write the metrics as JSON")
    p.add_argument("--inprocess", action="store_true",
                   help="run the same world and agents in this process, over the in-memory "
                   "transport: the same network, faults and run directory, no Zenoh")
    p.add_argument("--listen", metavar="ENDPOINT",
                   help="expose the run on this endpoint (a router; `decoynet watch` there)")
    p.add_argument("--agents-per-process", type=_positive, default=1, metavar="K",
                   help="host K decoys per process as asyncio tasks (default 1)")
    p.add_argument("--run-id", help="run id (default: time and random)")
    p.add_argument("--restart", choices=get_args(RestartPolicy), default="never",
                   help="restart a decoy process that fails (default never: the run goes "
                   "on without it, and the launcher reports the failure at the end)")
    p.add_argument("--restart-limit", type=_positive, default=3, metavar="N",
                   help="restarts per decoy process (default 3)")
    p.add_argument("--secure", type=Path, metavar="DIR",
                   help="mutual TLS and access control with the credentials in DIR (made "
                   "there for this run if DIR has none; see `decoynet secure init`)")

    p = sub.add_parser("chaos", help="strike a multi-process run with faults, then check it",
                       description="Run world + agent processes over Zenoh in lock-step while "
                       "a seeded nemesis strikes them: SIGKILL of an agent process (restarted, "
                       "it rejoins from its checkpoint), SIGSTOP of an agent and of the world "
                       "past the action deadline, a garbage client's flood, and in every "
                       "episode a partition, its heal and a burst of loss. Then check the "
                       "invariants (every episode completed, every tick recorded once, every "
                       "action the world took in decisions.csv, outages and late actions as "
                       "the faults make them, a replay bit for bit, no process left, memory "
                       "flat) and print them. Exit status 0 iff every one holds.")
    _add_config_args(p)
    _add_network_args(p)
    p.add_argument("--seed", type=int, help="root seed of the run and of the nemesis's plan")
    p.add_argument("--episodes", type=_positive,
                   help="number of episodes (default 100, or the config's)")
    p.add_argument("--out", type=Path, help="run directory (default runs/chaos-<run id>)")
    p.add_argument("--json", type=Path, metavar="PATH",
                   help="write the faults by kind and the invariants as JSON")

    p = sub.add_parser("secure", help="make a run's CA, certificates and Zenoh configs",
                       description="`decoynet secure init DIR --run-id R --agents N` writes "
                       "a CA, a certificate per role (world, agent-i, router, watcher) and "
                       "each role's Zenoh config (mutual TLS + access control: decoy i may "
                       "publish only on its own keys, the world only on the world's).")
    p.add_argument("action", choices=["init"], help="what to do")
    p.add_argument("dir", type=Path, metavar="DIR", help="folder for the credentials")
    p.add_argument("--run-id", required=True, help="the run these credentials are for")
    p.add_argument("--agents", type=_positive, default=4, metavar="N", help="decoys (4)")
    p.add_argument("--host", action="append", default=[], metavar="ADDR",
                   help="an address or name the certificates are valid for (repeatable; "
                   "default 127.0.0.1)")
    p.add_argument("--force", action="store_true",
                   help="replace the credentials DIR already holds (all of them)")

    p = sub.add_parser("world", help="run the world process of one run",
                       description="Serve one run: wait for every decoy, step the dynamics, "
                       "record the trace. Decoys join with `decoynet agent --id I`.")
    _add_experiment_args(p)
    p.add_argument("--run-id", required=True, help="the run's id, shared by every process")
    p.add_argument("--out", type=Path, help="write trace.csv and world.json here")
    _add_zenoh_args(p, "router")

    p = sub.add_parser("agent", help="run one or several decoys of a run",
                       description="Join run RUN as decoy I (or several, comma-separated); "
                       "the configuration comes from the world.")
    p.add_argument("--id", required=True, metavar="I[,J...]", help="decoy id(s), from 0")
    p.add_argument("--run-id", required=True, help="the run's id")
    p.add_argument("--checkpoint-dir", type=Path, metavar="DIR",
                   help="save learner state here; a restarted decoy resumes from it")
    _add_zenoh_args(p, None)

    p = sub.add_parser("watch", help="watch a running run live",
                       description="Connect to a run's endpoint (of any scenario) and show, "
                       "as they happen: the episode and tick, ticks per second and an ETA, "
                       "each agent's latest report, the age of what it heard of the others, "
                       "its late actions and the loss on its links, and the scenario's own "
                       "status lines (the honeypot: miss distances, separation; a matrix "
                       "game: the CCE gap of the play so far).")
    p.add_argument("--connect", required=True, metavar="ENDPOINT", help="the run's endpoint")
    p.add_argument("--run-id", default="*", help="only this run (default: any)")
    p.add_argument("--every", type=float, default=0.5, metavar="S", help="refresh period")
    p.add_argument("--for", dest="duration", type=float, metavar="S",
                   help="stop after S seconds (default: when the run ends)")
    p.add_argument("--zenoh-config", type=Path, metavar="FILE.json5",
                   help="a Zenoh config file, e.g. the watcher's credentials of a secured "
                   "run (creds/watcher.json5)")

    p = sub.add_parser("dashboard", help="see a running run live in a web browser",
                       description="Connect to a run's endpoint (of any scenario) and serve a "
                       "page that follows it live, ten updates a second: the episode, tick, "
                       "ticks per second and ETA; each agent's reports as time series; the "
                       "loss so far on each link and the age of what each agent heard of "
                       "each other, as N × N pictures; late actions and outages as they "
                       "happen; and the scenario's own view (the honeypot: a plan view of "
                       "the HVA, honeypot, false targets and attackers with their trails; a "
                       "matrix game: the CCE and CE gaps). The page needs no network beyond "
                       "this server; it keeps the last state when the run ends and follows "
                       "the next run on the same endpoint.")
    p.add_argument("--connect", required=True, metavar="ENDPOINT", help="the run's endpoint")
    p.add_argument("--host", default="127.0.0.1",
                   help="the address to serve on (default: loopback only; 0.0.0.0 for any)")
    p.add_argument("--port", type=int, default=8050, help="the port to serve on")
    p.add_argument("--run-id", default="*", help="only this run (default: the newest)")
    p.add_argument("--for", dest="duration", type=float, metavar="S",
                   help="stop after S seconds (default: when interrupted)")
    p.add_argument("--zenoh-config", type=Path, metavar="FILE.json5",
                   help="a Zenoh config file, e.g. the watcher's credentials of a secured "
                   "run (creds/watcher.json5)")

    p = sub.add_parser("sweep", help="run a grid of runs, here or on a Dask cluster; table "
                       "and plots",
                       description="Run every cell of a sweep file's grid (for example "
                       "topology × loss × latency × seeds) as world + decoy processes (or in "
                       "process), one after another here or each as a task on a Dask "
                       "cluster; append the results to OUT/results.csv (an interrupted sweep "
                       "resumes the cells finished with the same configuration), and plot "
                       "the success rate and Table 1's metrics against each dimension.")
    p.add_argument("file", type=Path, metavar="FILE.toml",
                   help="sweep file (see experiments/default_sweep.toml)")
    p.add_argument("--out", type=Path, help="output folder (default runs/sweep-<name>)")
    p.add_argument("--plots-only", action="store_true", help="only redraw the plots")
    p.add_argument("--executor", choices=get_args(ExecutorName),
                   help="where the cells run: one after another here (local, the default), "
                   "or each as a task on a Dask cluster (dask; needs decoynet[dask])")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="dask: submit to the cluster at this scheduler, e.g. "
                   "tcp://10.0.0.5:8786 (default: start a local cluster)")
    p.add_argument("--workers", type=_positive, metavar="N",
                   help="dask: worker processes of the local cluster (default 2)")

    p = sub.add_parser("table", help="reproduce Table 1 (three schemes over many seeds)",
                       description="Run the three schemes of Table 1 in process, vectorised "
                       "over seeds, and print mean ± std beside the paper's values.")
    _add_config_args(p)
    p.add_argument("--seeds", type=_positive, default=100, help="number of seeds (default 100)")
    p.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--scheme", action="append", metavar="NAME",
                   help="run only this scheme (repeatable): non_cooperative, "
                   "rm_rho_1_over_t, rm_rho_0.95 (default: these, the paper's three), or "
                   "rm_rho_adaptive (beyond the paper)")
    p.add_argument("--json", type=Path, metavar="PATH", help="write the table as JSON")
    p.add_argument("--plot", type=Path, metavar="FILE.png",
                   help="draw each metric per scheme beside the paper's")

    p = sub.add_parser("figures", help="write the paper's Figures 3-9 (PNG) and series (CSV)",
                       description="Run one seed of one scheme, or read a finished run's "
                       "trace (--from RUNDIR), and write the trajectories, FT separation, "
                       "range gate, miss distance, reward and regret plots.")
    _add_config_args(p)
    p.add_argument("--seed", type=int, default=0, help="seed of the episode (default 0)")
    p.add_argument("--scheme", default="rm_rho_0.95", metavar="NAME",
                   help="learning scheme, one of the table's (default rm_rho_0.95)")
    p.add_argument("--from", dest="run_dir", type=Path, metavar="RUNDIR",
                   help="draw a finished run's figures from its trace.csv and config.toml, "
                   "without simulating")
    p.add_argument("--episode", type=int, default=0, metavar="E",
                   help="with --from: the episode to draw (default 0)")
    p.add_argument("--animate", action="store_true",
                   help="also write the episode's plan view as an animation: ambush.gif, "
                   "and ambush.mp4 where ffmpeg is present")
    p.add_argument("--out", type=Path, default=Path("figures"),
                   help="output folder (default ./figures, which git ignores)")

    p = sub.add_parser("replay", help="recompute a recorded run in process, bit for bit",
                       description="Play a finished run again in this process from its "
                       "record (decisions.csv: which share of each peer every decoy acted "
                       "on, which actions came in time, who rejoined) and check that it "
                       "gives the recorded trace.csv and metrics.json exactly; a record that "
                       "was tampered with or cut short is refused with the tick where it "
                       "stops making sense. Any run of decoynet run or decoynet world: "
                       "lock-step or real time, with faults, restarts.")
    p.add_argument("run_dir", type=Path, metavar="RUNDIR", help="the run directory")
    p.add_argument("--json", type=Path, metavar="PATH",
                   help="write what the replay found (its metrics) as JSON")

    p = sub.add_parser("config", help="print the resolved configuration as TOML",
                       description="Print every configuration field with its value: a "
                       "starting point for --config FILE.toml.")
    _add_config_args(p)
    p.add_argument("--seed", type=int, help="override seed")
    p.add_argument("--episodes", type=_positive, help="override episodes")

    p = sub.add_parser("bench", help="benchmark the engine and the runtime (a table, JSON)",
                       description="Measure, in one run on this machine: the in-process engine "
                       "(agent-steps per second, wall time of Table 1), the Zenoh round trip "
                       "through the asyncio bridge, lock-step ticks per second for the world "
                       "and 4 decoy processes beside the same tick with no work in it and bare "
                       "(its science without the runtime), CPU per tick per process, the work "
                       "of a tick, the links' cost, deliveries per "
                       "topology, a 200-episode soak, real-time tick jitter and CPU (with the "
                       "no-work and bare ticks at the same pace), and scaling to 64 "
                       "decoys. Prints a table with each target met or missed; takes about 7 "
                       "minutes.")
    p.add_argument("--seeds", type=_positive, default=100, help="seeds for the table timing")
    p.add_argument("--no-scaling", action="store_true",
                   help="skip the scaling runs (N = 4 ... 64), about 2 minutes of the total")
    p.add_argument("--json", type=Path, metavar="PATH", help="write the figures as JSON")
    return parser


def _check_outputs(out: Path | None = None, json: Path | None = None,
                   plot: Path | None = None) -> None:
    """Refuse, before any work, an ``--out`` folder or a ``--json`` or ``--plot`` file that
    cannot be written."""
    from experiments.records import check_file, check_folder

    if out is not None:
        check_folder(out, "--out")
    for flag, path in (("--json", json), ("--plot", plot)):
        if path is not None:
            check_file(path, flag)


def _cmd_table(args: argparse.Namespace) -> int:
    from experiments.records import write_json
    from experiments.scenarios.honeypot.schemes import PAPER_SCHEMES
    from experiments.scenarios.honeypot.table import compute_table, format_table, plot_table

    cfg = _config_from(args)
    _check_outputs(json=args.json, plot=args.plot)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    schemes = args.scheme or list(PAPER_SCHEMES)

    def progress(name: str, wall_s: float) -> None:
        print(f"  {name}: {len(seeds)} seeds in {wall_s:.2f} s", file=sys.stderr)

    table = compute_table(cfg, seeds, schemes, progress)
    print(format_table(table))
    if args.json:
        write_json(args.json, table)
        print(f"wrote {args.json}", file=sys.stderr)
    if args.plot:
        print(f"wrote {plot_table(table, args.plot)}", file=sys.stderr)
    return 0


def _cmd_figures(args: argparse.Namespace) -> int:
    from experiments.scenarios.honeypot.batch import run_inprocess
    from experiments.scenarios.honeypot.figures import write_figures
    from experiments.scenarios.honeypot.schemes import scheme_of

    _check_outputs(out=args.out)
    if args.run_dir is not None:
        cfg, trace, b = _recorded(args.run_dir, args.episode)
        label = f"{scheme_of(cfg.learner)}, run {args.run_dir.name}"
    else:
        cfg = _config_from(args).with_scheme(args.scheme)
        trace, b, label = run_inprocess(cfg.world, cfg.learner, [args.seed]), 0, args.scheme
    for path in write_figures(cfg.world, trace, args.out, b, label):
        print(path)
    if args.animate:
        from experiments.scenarios.honeypot.animation import animate

        for path in animate(cfg.world, trace, args.out, b, label):
            print(path)
    return 0


def _recorded(run_dir: Path, episode: int) -> tuple[ExperimentConfig, Any, int]:
    """A finished honeypot run's configuration, trace and the trace's index of
    ``episode``."""
    from experiments.scenarios.honeypot.records import read_trace

    cfg = load_config(run_dir / "config.toml")
    if cfg.scenario != "honeypot":
        raise ExperimentError(f"--from {run_dir}: figures draws the honeypot's figures; this "
                              f"run is of scenario {cfg.scenario!r}")
    path = run_dir / "trace.csv"
    if not path.exists():
        raise ExperimentError(f"--from {run_dir}: no trace.csv there")
    trace, episodes = read_trace(path, cfg.world, cfg.learner, cfg.seed)
    if episode not in episodes:
        raise ExperimentError(f"--from {run_dir}: no episode {episode} in its trace "
                              f"(episodes {episodes})")
    return cfg, trace, episodes.index(episode)


def _cmd_replay(args: argparse.Namespace) -> int:
    from experiments.records import write_json
    from experiments.replay import replay

    _check_outputs(json=args.json)
    found = replay(args.run_dir)
    print(f"replayed {args.run_dir}: {found.ticks} ticks, {found.actions} actions of which "
          f"{found.actions - found.on_time} came late; trace.csv and metrics.json identical, "
          f"bit for bit")
    _print_metrics(found.episodes, load_config(args.run_dir / "config.toml"))
    if args.json:
        write_json(args.json, found.as_dict())
    return 0


def _cmd_config(args: argparse.Namespace) -> int:
    from experiments.config import field_notes
    from experiments.toml_out import to_toml

    cfg = _config_from(args)
    print(to_toml(cfg.model_dump(mode="json"), field_notes(cfg)), end="")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from experiments.bench import format_bench, run_bench
    from experiments.records import write_json

    _check_outputs(json=args.json)
    result = run_bench(seeds=args.seeds, scale=not args.no_scaling,
                       on_progress=lambda m: print(f"bench: {m}", file=sys.stderr))
    print(format_bench(result))
    if args.json:
        write_json(args.json, result)
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


def _parse_ids(text: str) -> list[int]:
    try:
        ids = [int(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise ExperimentError(f"--id must be integers separated by commas, got {text!r}") from exc
    if not ids or min(ids) < 0:
        raise ExperimentError(f"--id must name decoys 0, 1, ...; got {text!r}")
    return ids


def _cmd_world(args: argparse.Namespace) -> int:
    from experiments.processes import until_signal, world_process

    cfg = _config_from(args)
    _check_outputs(out=args.out)
    result = event_loop.run(until_signal(world_process(cfg, args.run_id, _session_from(args),
                                                    args.out)),
                            loop=event_loop.chosen(paces_real_time=cfg.runtime.realtime))
    if args.out is not None:
        print(f"run directory: {args.out}", file=sys.stderr)
        _print_metrics(result.episodes, cfg)
    return 0 if result.complete else 1


def _cmd_agent(args: argparse.Namespace) -> int:
    from experiments.processes import agent_process, until_signal

    ids = _parse_ids(args.id)
    stats = event_loop.run(until_signal(agent_process(args.run_id, ids, _session_from(args),
                                                   args.checkpoint_dir)))
    log.info("decoys %s done: %s", ids, stats)
    return 0


def _print_metrics(episodes: list[dict[str, Any]], cfg: ExperimentConfig) -> None:
    """One line per episode with the scenario's metrics, then its notes."""
    names = [n for n in cfg.plugin.metric_names or (episodes[0] if episodes else ())
             if n != "episode"]
    if episodes:
        print(f"{'episode':>7} " + " ".join(f"{n:>20}" for n in names))
    for k, e in enumerate(episodes):
        print(f"{k:>7} " + " ".join(f"{_fmt(e.get(n)):>20}" for n in names))
    notes = cfg.plugin.notes
    for line in notes(cfg.world, cfg.learner) if notes else []:
        print(line)


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):  # four significant digits below 10, then 0.1
        return f"{value:.4g}" if abs(value) < 10.0 else f"{value:.1f}"
    return str(value)


def _cmd_run(args: argparse.Namespace) -> int:
    from experiments.processes import (
        LAUNCHER_LOOP,
        ChildFailed,
        LaunchOptions,
        launch,
        new_run_id,
        run_in_memory,
        run_json,
        until_signal,
    )
    from experiments.records import write_json

    cfg = _config_from(args)
    run_id = args.run_id or new_run_id()
    out = args.out or Path("runs") / run_id
    _check_outputs(out=out, json=args.json)
    opts = LaunchOptions(out=out, listen=args.listen, run_id=run_id,
                         agents_per_process=args.agents_per_process, verbose=args.verbose,
                         restart=args.restart, restart_limit=args.restart_limit,
                         secure=args.secure, on_progress=lambda m: print(m, file=sys.stderr))
    job = (run_in_memory(cfg, out, run_id, args.agents_per_process) if args.inprocess
           else launch(cfg, opts))
    failed: ChildFailed | None = None
    try:
        result = event_loop.run(until_signal(job), loop=event_loop.chosen(
            paces_real_time=cfg.runtime.realtime) if args.inprocess else LAUNCHER_LOOP)
    except KeyboardInterrupt:
        print(f"interrupted: what was recorded is in {out} (marked incomplete)",
              file=sys.stderr)
        return 130
    except ChildFailed as exc:
        if exc.result is None:
            raise
        failed, result = exc, exc.result  # a decoy died: its results still count
    print(f"run directory: {out}", file=sys.stderr)
    _print_metrics(result.episodes, cfg)
    if args.json:
        write_json(args.json, run_json(cfg, result))
    if failed is not None:
        print(f"decoynet run: error: {failed}", file=sys.stderr)
        return 2
    return 0 if result.complete else 1


def _cmd_chaos(args: argparse.Namespace) -> int:
    from experiments.chaos import chaos, format_report
    from experiments.processes import LAUNCHER_LOOP, new_run_id, until_signal
    from experiments.records import write_json

    if args.episodes is None and args.config is None:
        args.episodes = 100
    cfg = _config_from(args)
    out = args.out or Path("runs") / f"chaos-{new_run_id()}"
    _check_outputs(out=out, json=args.json)
    report = event_loop.run(until_signal(chaos(cfg, out, cfg.seed, say=lambda m: print(
        m, file=sys.stderr))), loop=LAUNCHER_LOOP)
    print(format_report(report))
    if args.json:
        write_json(args.json, report.as_dict())
    return 0 if report.holds else 1


def _cmd_sweep(args: argparse.Namespace) -> int:
    from experiments.sweep import load_sweep, plot_sweep, run_sweep

    spec = load_sweep(args.file, executor=args.executor, scheduler=args.scheduler,
                      workers=args.workers)
    out = args.out or Path("runs") / f"sweep-{args.file.stem}"
    _check_outputs(out=out)
    results = out / "results.csv"
    failed = 0
    if not args.plots_only:
        report = run_sweep(spec, out)
        results, failed = report.results, len(report.failed)
        if report.retried:
            print(f"{report.retried} cell(s) ran again after their worker died",
                  file=sys.stderr)
        for cell, error in report.failed:
            print(f"decoynet sweep: cell {cell} failed: {error}", file=sys.stderr)
    for path in plot_sweep(spec, results, out):
        print(path)
    print(results)
    if failed:
        print(f"decoynet sweep: {failed} cell(s) failed; their rows are missing, and a rerun "
              "into the same --out tries them again", file=sys.stderr)
    return 1 if failed else 0


def _cmd_secure(args: argparse.Namespace) -> int:
    from comms import secure
    from comms.keys import check_run_id
    from experiments.records import check_folder

    check_run_id(args.run_id)
    check_folder(args.dir, "DIR")
    for path in secure.init(args.dir, args.run_id, args.agents,
                            tuple(args.host) or ("127.0.0.1",), force=args.force):
        print(path)
    print(f"keep {args.dir / 'ca.key'} private; hand each host only its role's files",
          file=sys.stderr)
    return 0


def _cmd_watch(args: argparse.Namespace) -> int:
    from experiments.watch import watch

    return event_loop.run(watch(args.connect, args.run_id, args.every, args.duration,
                                args.zenoh_config))


def _cmd_dashboard(args: argparse.Namespace) -> int:
    from experiments.dashboard import serve

    return event_loop.run(serve(args.connect, args.host, args.port, args.zenoh_config,
                                args.run_id, args.duration), loop="asyncio")  # Tornado's


COMMANDS = {
    "run": _cmd_run,
    "world": _cmd_world,
    "agent": _cmd_agent,
    "watch": _cmd_watch,
    "dashboard": _cmd_dashboard,
    "chaos": _cmd_chaos,
    "sweep": _cmd_sweep,
    "secure": _cmd_secure,
    "table": _cmd_table,
    "figures": _cmd_figures,
    "replay": _cmd_replay,
    "config": _cmd_config,
    "bench": _cmd_bench,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``decoynet``; returns the exit status.

    decoynet's own errors (a mistake in what it was asked, a failure outside it) are one
    line and exit 2 (1 when a run's process failed); anything else is a bug in decoynet,
    shown with its traceback and exit 70.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * args.verbose,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    if old := stale():
        log.warning("%s compiled before %s source last changed: this runs the code as "
                    "compiled; `make` (or python experiments/native.py) compiles it again",
                    ", ".join(old), "its" if len(old) == 1 else "their")
    try:
        if args.event_loop is not None:
            event_loop.choose(args.event_loop)
        return COMMANDS[args.command](args)
    except ScenarioFailed as exc:
        return _scenario_failed(args.command, exc)
    except DecoynetError as exc:
        print(f"decoynet {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_status if isinstance(exc, ChildFailed) else 2
    except ExceptionGroup as group:
        leaves = _leaves(group)
        if not all(isinstance(leaf, DecoynetError) for leaf in leaves):
            return _bug(args.command, group)
        failed = [leaf for leaf in leaves if isinstance(leaf, ScenarioFailed)]
        if failed:
            return _scenario_failed(args.command, failed[0])
        for leaf in leaves:
            print(f"decoynet {args.command}: error: {type(leaf).__name__}: {leaf}",
                  file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"decoynet {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader left (`| head`): not an error of decoynet's
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except Exception as exc:  # anything else is a bug: shown as one
        return _bug(args.command, exc)


#: The exit status of a bug in decoynet (EX_SOFTWARE).
BUG_EXIT = 70

#: Where decoynet calls a scenario's code: frames of these files are not the scenario's.
_RUNTIME_FILES = ("world/node.py", "agents/node.py", "agents/protocol.py", "comms/errors.py",
                  "experiments/processes.py", "experiments/scenarios.py")


def _scenario_failed(command: str, exc: ScenarioFailed) -> int:
    """The scenario's own bug: one line naming it, then the traceback of its own frames."""
    import traceback

    frames = [f for f in traceback.extract_tb(exc.error.__traceback__)
              if not f.filename.endswith(_RUNTIME_FILES) and not f.filename.startswith("<")]
    print(f"decoynet {command}: error: {exc}", file=sys.stderr)
    if isinstance(exc.error, SyntaxError):  # where in its file, with a caret
        print("".join(traceback.format_exception_only(exc.error)), end="", file=sys.stderr)
    elif frames:
        print("the scenario's code, where it raised:", file=sys.stderr)
        print("".join(traceback.format_list(frames)), end="", file=sys.stderr)
    return SCENARIO_EXIT


def _bug(command: str, exc: BaseException) -> int:
    import traceback

    traceback.print_exception(exc, file=sys.stderr)
    print(f"decoynet {command}: this is a bug in decoynet, not a mistake in what you asked. "
          f"Please report it with the command line and the traceback above.", file=sys.stderr)
    return BUG_EXIT


def _leaves(group: BaseExceptionGroup[BaseException]) -> list[BaseException]:
    out: list[BaseException] = []
    for exc in group.exceptions:
        out.extend(_leaves(exc) if isinstance(exc, BaseExceptionGroup) else [exc])
    return out


if __name__ == "__main__":
    sys.exit(main())
