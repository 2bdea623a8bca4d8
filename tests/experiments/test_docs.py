"""The guides in docs/ run as printed: the scenario author's complete example and its
command, and its sweep file."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest

from experiments.sweep import SweepSpec

GUIDE = (Path(__file__).parents[2] / "docs" / "scenarios.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"```(\w+)\n(.*?)```", GUIDE, flags=re.S)


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_the_authors_example_runs_as_printed(tmp_path: Path) -> None:
    (code,) = [b for lang, b in BLOCKS if lang == "python" and b.startswith("# consensus.py")]
    (command,) = [b.strip() for lang, b in BLOCKS if lang == "sh" and "consensus:" in b]
    (tmp_path / "consensus.py").write_text(code, encoding="utf-8")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    for extra in ("", " --inprocess"):
        done = subprocess.run(command + extra + " --json result.json", shell=True,
                              cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=150, check=False)
        assert done.returncode == 0, done.stderr
        episodes = json.loads((tmp_path / "result.json").read_text())["episodes"]
        assert len(episodes) == 3 and {"agreed_at", "ones"} == set(episodes[0])
        assert any(e["agreed_at"] is not None for e in episodes)  # the majority spreads
    (first, second) = sorted(tmp_path.glob("runs/*/trace.csv"))
    assert first.read_text() == second.read_text()  # over Zenoh as in process
    lines = first.read_text().splitlines()
    assert len(lines) == 1 + 3 * 30 * 5  # 30 ticks an episode, as the guide says


def test_the_sweep_reference_is_a_valid_sweep_file() -> None:
    (text,) = [b for lang, b in BLOCKS if lang == "toml"]
    spec = SweepSpec.model_validate(tomllib.loads(text))
    assert spec.mode == "memory" and len(spec.cells()) == 4


ROOT = Path(__file__).parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _blocks(text: str) -> list[str]:
    """Every ``decoynet …`` command of a page's shell blocks, continuation lines joined,
    comments and a trailing ``&`` dropped."""
    found = []
    for lang, block in re.findall(r"```(\w+)\n(.*?)```", text, flags=re.S):
        if lang not in ("sh", "bash", "console"):
            continue
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split(" #")[0].strip().removesuffix("&").strip()
            if line.startswith(("decoynet ", ".venv/bin/decoynet ")):
                found.append(line.split("decoynet ", 1)[1])
    return found


def _inline(text: str) -> list[str]:
    """The ``decoynet …`` commands quoted in a page's text (often a part of one)."""
    return re.findall(r"`(?:\.venv/bin/)?decoynet ([^`]+)`", text)


def _options(parser: Any) -> dict[str, set[str]]:
    """Each command of ``parser`` with its options (the top level's as ``""``)."""
    import argparse

    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    top = set(parser._option_string_actions)
    return {"": top, **{name: set(p._option_string_actions) | top
                        for name, p in commands.choices.items()}}


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_every_command_a_page_shows_is_one_decoynet_takes(page: Path) -> None:
    """Each command printed in a shell block of the README and the guides parses as the
    command line parses it; each one quoted in their text names a command and options
    that exist."""
    import shlex

    from experiments.cli import build_parser

    parser = build_parser()
    text = page.read_text(encoding="utf-8")
    for command in _blocks(text):
        try:
            parser.parse_args(shlex.split(command))
        except SystemExit as exc:
            raise AssertionError(f"{page.name}: `decoynet {command}` does not parse") from exc
    options = _options(parser)
    for command in _inline(text):
        words = [w for w in re.split(r"[\s\[\]|=]+", command) if w]
        name = next((w for w in words if not w.startswith("-")), "")
        if words and words[0].startswith("-"):  # options of decoynet itself first
            name = next((w for w in words[1:] if w in options), "")
        assert name in options, f"{page.name}: `decoynet {command}`: no command {name!r}"
        for flag in (w for w in words if w.startswith("--")):
            assert flag in options[name], f"{page.name}: `decoynet {command}`: no {flag}"


def test_the_pages_show_commands() -> None:
    pages = [p.read_text(encoding="utf-8") for p in PAGES]
    assert sum(len(_blocks(t)) for t in pages) >= 10
    assert sum(len(_inline(t)) for t in pages) >= 30
