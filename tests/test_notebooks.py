"""The derivation notebooks execute, for the paper's robot and for another one."""

from __future__ import annotations

from pathlib import Path

import jupytext
import pytest
from nbclient import NotebookClient

from twr_symbolic import generated

ROOT = Path(__file__).parents[1]
NOTEBOOKS = sorted((ROOT / "derivation").glob("[0-9][0-9]_*.py"))


def test_the_notebooks_are_there():
    names = [path.stem for path in NOTEBOOKS]
    assert names == [
        "01_equations_of_motion",
        "02_linearization",
        "03_feedback_linearization",
        "04_lqr",
        "05_backstepping",
        "06_closed_loop_results",
        "07_robustness",
        "08_rigid_body_and_mujoco",
        "09_estimation",
        "10_identification",
        "11_tuning",
    ]


def _execute(path: Path, folder: Path, cwd: Path, monkeypatch) -> list[dict]:
    """Run the notebook on the artefacts of ``folder``; its code cells' outputs."""
    monkeypatch.setenv(generated.GENERATED, str(folder))  # the kernel inherits it
    notebook = jupytext.read(path)
    client = NotebookClient(
        notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}
    )
    client.execute()
    return [out for cell in notebook.cells if cell.cell_type == "code" for out in cell.outputs]


def _text(outputs: list[dict]) -> str:
    parts = []
    for output in outputs:
        parts.append(output.get("text", ""))
        data = output.get("data", {})
        parts.append(data.get("text/markdown", "") + data.get("text/plain", ""))
    return "\n".join(parts)


#: Symbols only, no robot's numbers: the tall robot's run would be the same run.
SYMBOLIC = {"01_equations_of_motion"}
#: Notebooks run on the paper robot only: those, and 10, which fits and regenerates twice
#: (a minute) and whose tall robot's run adds nothing it does not show.
PAPER_ONLY = SYMBOLIC | {"10_identification"}
CASES = [
    pytest.param(path, robot, id=f"{robot}-{path.stem}")
    for robot in ("paper", "tall")
    for path in NOTEBOOKS
    if robot == "paper" or path.stem not in PAPER_ONLY
]


@pytest.mark.slow
@pytest.mark.parametrize(("path", "robot"), CASES)
def test_notebook_executes(path, robot, request, tmp_path, monkeypatch):
    """Every notebook runs without an error; from 02 on, it names the robot it shows.

    The tall robot is not the paper's, and its backstepping design falls on the sine
    (nominally, and under mismatch in nearly every sample): the cases with nothing to
    report, a settling time or a distribution over no upright run, are exercised.
    """
    if robot == "paper":
        folder, label = ROOT / "generated", "paper"
    else:
        folder, label = request.getfixturevalue("tall_generated"), "tall.toml"
    outputs = _execute(path, folder, tmp_path, monkeypatch)
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert errors == []
    text = _text(outputs)
    if path.stem not in SYMBOLIC:
        assert f"{label} (" in text
    if robot == "tall":  # the empty cases were there to be shown
        assert {"06_closed_loop_results": "fell at", "07_robustness": "ss error —"}.get(
            path.stem, ""
        ) in text
