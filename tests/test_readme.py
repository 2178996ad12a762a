"""The README's code blocks run, as a user would type them, and print what it shows.

The blocks are read by pytest-codeblocks (its markers: ``expected-output``, ``cont``,
``pytest.mark.skip``). Each ``sh`` and ``python`` block runs in order, in one folder
that stands for the user's: a copy of ``generated/`` and ``examples/``, the installed
``twr-symbolic`` on the PATH. A block with an expected output must print exactly that
on standard output. The only blocks not run are those marked to skip, and which they
are is checked too: the ``make`` commands, which set up and run this suite itself
(their targets have their own tests).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from pytest_codeblocks.main import extract_from_file

from twr_symbolic import generated

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BLOCKS = [b for b in extract_from_file(README) if b.syntax in ("sh", "python")]
RUN = [b for b in BLOCKS if not any("skip" in mark for mark in b.marks)]


def test_only_the_make_blocks_are_skipped():
    skipped = [b for b in BLOCKS if b not in RUN]
    assert skipped, "the README shows the make commands"
    for block in skipped:
        commands = [line for line in block.code.splitlines() if line and line[0] != "#"]
        assert all(line.startswith("make ") for line in commands), block.code


def test_the_toml_examples_are_the_shipped_ones():
    """The robot the README shows is ``examples/tall.toml``, byte for byte, and the
    hardware tables it shows are ``examples/hobby.toml``'s."""
    shown = [b.code for b in extract_from_file(README) if b.syntax == "toml"]
    assert (ROOT / "examples" / "tall.toml").read_text() in shown
    assert shown[1] in (ROOT / "examples" / "hobby.toml").read_text()
    for text in shown:
        tomllib.loads(text)


@pytest.fixture(scope="module")
def home(tmp_path_factory) -> Path:
    """The user's folder: their generated artefacts and the example robot."""
    folder = tmp_path_factory.mktemp("user")
    shutil.copytree(ROOT / "generated", folder / "generated")
    shutil.copytree(ROOT / "examples", folder / "examples")
    return folder


@pytest.mark.slow
@pytest.mark.parametrize("block", RUN, ids=[f"line {b.lineno}" for b in RUN])
def test_readme_block(block, home):
    env = {k: v for k, v in os.environ.items() if k != generated.GENERATED}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env['PATH']}"
    if block.syntax == "sh":
        command = ["sh", "-c", "set -e\n" + block.code]
    else:
        command = [sys.executable, "-c", block.code]
    run = subprocess.run(command, cwd=home, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"README line {block.lineno}:\n{block.code}\n{run.stderr}"
    assert "Traceback" not in run.stderr, run.stderr
    if block.expected_output is not None:
        assert run.stdout == block.expected_output, f"README line {block.lineno}"
