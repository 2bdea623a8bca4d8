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
