"""An installed wheel carries the generated artefacts; both backends work from it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _warnings(text: str) -> list[str]:
    """The lines of pip's output that warn (the index's own notices aside)."""
    return [
        line for line in text.splitlines()
        if "warn" in line.lower() and "is ignored: it is neither a file nor a directory" not in line
    ]  # fmt: skip


USE_THE_WHEEL = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    import numpy as np
    import twr_symbolic
    from twr_symbolic.generated import artefacts, load
    assert Path(twr_symbolic.__file__).is_relative_to(sys.prefix), twr_symbolic.__file__
    assert artefacts().is_relative_to(sys.prefix), artefacts()
    x, yd, c = np.array([0.02, 0.1, -0.3, 0.4]), np.zeros(5), np.full(4, 15.0)
    a = float(load("twr_backstepping_pitch")(x, yd, c))
    b = float(load("twr_backstepping_pitch", backend="c")(x, yd, c))
    from twr_symbolic.studies import scenarios
    run = scenarios.simulate("balance", engine="c", duration=0.5)  # the C loop, from the wheel
    assert run.trajectory.status == "ok", run.trajectory.status
    print(repr(a), repr(b))
    """
)


@pytest.mark.slow
def test_wheel_installs_and_loads_both_backends(tmp_path):
    # Build from a clean copy of what the wheel is made of, so the checkout stays clean.
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md"):
        shutil.copy(ROOT / name, source / name)
    for name in ("src", "generated"):
        ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
        shutil.copytree(ROOT / name, source / name, ignore=ignore)
    wheels = tmp_path / "wheels"
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
         "--wheel-dir", str(wheels), str(source)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    assert _warnings(built.stderr) == []  # a newcomer's install prints nothing to worry about
    (wheel,) = wheels.glob("twr_symbolic-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        shipped = {n for n in archive.namelist() if n.startswith("twr_symbolic/_generated/")}
    manifest = json.loads((ROOT / "generated" / "manifest.json").read_text())
    assert shipped == {
        f"twr_symbolic/_generated/{n}" for n in ["manifest.json", *manifest["files"]]
    }

    # The suite's compile cache: what the checkout's runs compiled is not compiled again
    # (objects are keyed by content, so the wheel's identical sources find them).
    cache = Path(os.environ["TWR_SYMBOLIC_CACHE"])

    # A fresh environment; its dependencies (casadi, sympy, numpy, scipy) are borrowed from
    # the development environment through a .pth line, not installed again.
    env = tmp_path / "env"
    venv.create(env, with_pip=False)
    python = env / "bin" / "python"
    purelib = subprocess.run(
        [python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
        check=True, capture_output=True, text=True,
    ).stdout.strip()  # fmt: skip
    (Path(purelib) / "dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet",
         "--no-deps", str(wheel)],
        check=True, capture_output=True,
    )  # fmt: skip

    run = subprocess.run(
        [python, "-c", USE_THE_WHEEL],
        cwd=tmp_path,
        env={"TWR_SYMBOLIC_CACHE": str(cache), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    a, b = (float(v) for v in run.stdout.split())
    assert a == b and abs(a) > 1.0  # the same nonzero voltage from both backends
    assert list(cache.rglob("libtwr_generated.so"))

    # A user's robot, from the installed command: regenerate writes ./generated, and
    # every command then uses it and names it.
    user = tmp_path / "user"
    user.mkdir()
    shutil.copy(ROOT / "examples" / "tall.toml", user / "tall.toml")
    command = env / "bin" / "twr-symbolic"
    environment = {"TWR_SYMBOLIC_CACHE": str(cache), "PATH": "/usr/bin:/bin"}

    def twr(*args):
        done = subprocess.run(
            [command, *args], cwd=user, env=environment, capture_output=True, text=True
        )
        assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
        return done.stdout

    twr("regenerate", "--params", "tall.toml")
    assert (
        json.loads((user / "generated" / "manifest.json").read_text())["parameter_source"]
        == "tall.toml"
    )
    named = "controllers designed for tall.toml ("
    assert named in twr("simulate", "--scenario", "sine")
    assert named in twr("robustness", "--runs", "4")
    twr("demo", "--no-plots", "--out", "demo")
    assert named in (user / "demo" / "metrics.md").read_text()

    # The editable install `make setup` does is as quiet.
    editable = tmp_path / "editable"
    venv.create(editable, with_pip=False)
    (Path(str(purelib).replace(str(env), str(editable))) / "dependencies.pth").write_text(
        sysconfig.get_path("purelib") + "\n"
    )
    installed = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(editable / "bin" / "python"), "install",
         "--quiet", "--no-deps", "--no-build-isolation", "--editable", str(source)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    assert _warnings(installed.stderr) == []
