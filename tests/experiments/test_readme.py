"""The README's "Your own world" and "Your own agent" run exactly as printed."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

README = (Path(__file__).parents[2] / "README.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"```(\w+)\n(.*?)```", README, flags=re.S)


def _example(module: str) -> tuple[str, str]:
    """The file ``module``.py as printed, and the command printed to run it."""
    (code,) = [b for lang, b in BLOCKS if lang == "python" and b.startswith(f"# {module}.py")]
    (command,) = [b.strip() for lang, b in BLOCKS if lang == "sh" and f"{module}:SCENARIO" in b]
    return code, command


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("module", ["rendezvous", "fictitious"])
def test_a_readme_example_runs_as_printed(module: str, tmp_path: Path) -> None:
    code, command = _example(module)
    assert len(code.splitlines()) < 40
    (tmp_path / f"{module}.py").write_text(code, encoding="utf-8")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    done = subprocess.run(command, shell=True, cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=100, check=False)
    assert done.returncode == 0, done.stderr
    (trace,) = tmp_path.glob("runs/*/trace.csv")
    df = pd.read_csv(trace)
    if module == "rendezvous":
        spread = df.groupby("tick")["x"].agg(lambda x: x.max() - x.min())
        assert spread.iloc[-1] < 0.2 * spread.iloc[0]  # they met, on a lossy ring
    else:
        assert "cce_gap" in done.stdout and df["tick"].max() == 500
