"""Every ```python block of README.md runs as written, each on its own, in a time budget."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BUDGET_S = 180  # per block, on a shared 2-core machine; every block takes a few seconds

BLOCKS = re.findall(r"^```python\n(.*?)^```$", README.read_text(), flags=re.S | re.M)


def _heading(code: str) -> str:
    """The README section a block sits in (for the test id)."""
    text = README.read_text()
    before = re.sub(r"^```.*?^```$", "", text[: text.index(code)], flags=re.S | re.M)
    titles = re.findall(r"^#+ (.+)$", before, flags=re.M)
    return titles[-1] if titles else "intro"


def test_the_readme_has_its_python_blocks():
    assert len(BLOCKS) >= 9, f"found {len(BLOCKS)} python blocks: is the fence format changed?"


@pytest.mark.parametrize(
    "code", BLOCKS, ids=[f"{i}-{_heading(b)}".replace(" ", "_") for i, b in enumerate(BLOCKS)]
)
def test_readme_block_runs_verbatim(code):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "SDL_VIDEODRIVER": "dummy",
           "OMP_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=BUDGET_S)
    assert run.returncode == 0, f"README block failed:\n{code}\n--- stderr ---\n{run.stderr[-3000:]}"
