"""The runtime's hot modules compiled: every message of a run passes through them.

The modules of :data:`MODULES` (the transports' queue and the in-memory transport, the
blame around the scenario's calls, the codec, the payload checks, the keys, an agent
process's inbox, board and tick, the world's tick and its records) are compiled by mypyc,
mypy's compiler, from the same typed source into C extensions beside their sources, which
Python then imports in their place: the same code, its calls, attributes and loops in C
(the null scenario in memory ticks 1.8 times as fast; over Zenoh the runtime costs a fifth
less CPU). ``make`` builds them once, and again whenever one of their sources changed
(``python experiments/native.py``); ``python experiments/native.py --clean`` removes them,
and the runtime is pure Python again (what a profiler such as py-spy or cProfile can see
into). Without a C compiler the build says so and the runtime runs as pure Python. An
extension older than its source would run code that is no longer there: ``decoynet`` warns
of it, and the tests refuse to run on it.

Run as a script (``python experiments/native.py``, as ``make`` does), not as
``python -m experiments.native``: the package imports the modules this replaces, and a
compiled one that cannot load would stop it from removing them.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.machinery
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

#: The modules compiled, by their dotted names.
MODULES: tuple[str, ...] = (
    "comms.blame", "comms.codec", "comms.keys", "comms.memory", "comms.payload",
    "comms.transport",
    "agents.board", "agents.inbox", "agents.node", "world.node", "world.recorder",
)

#: The name of the library the compiled modules share (``decoynet__mypyc.*.so``).
GROUP = "decoynet"

ROOT = Path(__file__).resolve().parents[1]
#: decoynet's packages, none of which holds an extension but the compiled modules.
PACKAGES = ("agents", "comms", "experiments", "world")


def source(module: str) -> Path:
    """The source file of ``module``."""
    return ROOT.joinpath(*module.split(".")).with_suffix(".py")


def extension(module: str) -> Path | None:
    """The compiled extension of ``module`` beside its source, if there is one."""
    src = source(module)
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = src.with_name(src.stem + suffix)
        if path.exists():
            return path
    return None


def compiled() -> list[str]:
    """The modules of :data:`MODULES` that Python imports compiled."""
    return [m for m in MODULES if extension(m) is not None]


def stale() -> list[str]:
    """The compiled modules whose source changed since they were compiled."""
    out = []
    for m in MODULES:
        ext = extension(m)
        if ext is not None and ext.stat().st_mtime < source(m).stat().st_mtime:
            out.append(m)
    return out


def clean() -> None:
    """Remove every compiled module (of :data:`MODULES` or once of it) and their shared
    library: pure Python again."""
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        ROOT.joinpath(f"{GROUP}__mypyc{suffix}").unlink(missing_ok=True)
        for package in PACKAGES:
            for ext in ROOT.joinpath(package).rglob(f"*{suffix}"):
                ext.unlink()


@contextlib.contextmanager
def _in_root() -> Iterator[None]:
    before = Path.cwd()
    os.chdir(ROOT)
    try:
        yield
    finally:
        os.chdir(before)


def build() -> None:
    """Compile :data:`MODULES` into extensions beside their sources (a minute or two).

    Raises:
        ImportError: no mypyc (decoynet installed without its dev extra).
        SystemExit: mypyc refused a module (what it said is printed above).
        Exception: the C compiler failed (a ``distutils`` error).
    """
    from mypyc.build import mypycify
    from setuptools import Distribution

    paths = [str(source(m).relative_to(ROOT)) for m in MODULES]
    with tempfile.TemporaryDirectory(prefix="decoynet-native-") as tmp, _in_root():
        # A distribution of the extensions alone (not decoynet's, from pyproject.toml).
        dist = Distribution({
            "name": "decoynet-native", "script_name": "native",
            "ext_modules": mypycify(paths, opt_level="3", group_name=GROUP,
                                    target_dir=str(Path(tmp) / "c")),
            "script_args": ["--quiet", "build_ext", "--inplace",
                            "--build-temp", str(Path(tmp) / "temp")]})
        dist.parse_command_line()
        dist.run_commands()


def main(argv: list[str] | None = None) -> int:
    """``python experiments/native.py [--clean]``."""
    parser = argparse.ArgumentParser(
        prog="python experiments/native.py",
        description="Compile the runtime's hot modules with mypyc (only when a source "
                    "changed since, or none is compiled), or remove them.")
    parser.add_argument("--clean", action="store_true",
                        help="remove the compiled modules: the runtime runs as pure Python")
    args = parser.parse_args(argv)
    if args.clean:
        clean()
        print("the runtime is pure Python")
        return 0
    if len(compiled()) == len(MODULES) and not stale():
        print(f"the runtime's {len(MODULES)} hot modules are compiled and current")
        return 0
    clean()  # none half-built: every module of the group from the same sources
    try:
        build()
    except (Exception, SystemExit) as exc:  # no mypyc, a type error, a compiler's error
        clean()
        print(f"the runtime runs as pure Python: compiling it failed ({exc})",
              file=sys.stderr)
        return 0
    print(f"compiled the runtime's hot modules: {', '.join(compiled())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
