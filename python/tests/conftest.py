"""Shared helpers of the Python tests: the repository root, the xtask runner."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path
from typing import List, Sequence

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


def xtask_command() -> List[str]:
    """The xtask runner: $BIPED_XTASK (the path of an xtask binary; `cargo
    xtask test` sets it to its own), else `cargo xtask` at the repository
    root."""
    exe = os.environ.get("BIPED_XTASK")
    if exe:
        return [exe]
    return ["cargo", "xtask"]


def xtask(args: Sequence[str], check: bool = True) -> subprocess.CompletedProcess:
    """Run `cargo xtask ARGS` at the repository root; text output captured."""
    p = subprocess.run(
        xtask_command() + [str(a) for a in args],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if check and p.returncode != 0:
        raise AssertionError(
            f"xtask {' '.join(map(str, args))} failed ({p.returncode}):\n{p.stderr}"
        )
    return p


@pytest.fixture(scope="session")
def paper_path() -> Path:
    return SCENARIOS / "paper.ron"
