"""Nothing lost, nothing foreign loaded: regeneration targets, checked artefacts, the C cache.

Each test breaks something on purpose (a target that is not regeneration's, a
tampered file, a planted library, a signal or a crash mid-swap) and checks that
the toolkit refuses it with one message, or recovers, and never destroys a file
or runs code nobody built.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from battery import PLANTED
from battery import tree as _tree
from helpers import interruptible

from twr_symbolic import cache as cache_module
from twr_symbolic import cli, compiler, generated, outputs
from twr_symbolic.codegen import regenerate
from twr_symbolic.runtime import artefacts
from twr_symbolic.studies import scenarios

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "generated"


def _one_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("twr-symbolic: error: "), err
    return lines[0]


@pytest.fixture
def copy(tmp_path) -> Path:
    """A private copy of the committed artefacts."""
    target = tmp_path / "generated"
    shutil.copytree(COMMITTED, target)
    return target


# --- regeneration replaces only what it wrote ----------------------------------------------


def _foreign(tmp_path: Path) -> Path:
    folder = tmp_path / "thesis"
    (folder / "sub").mkdir(parents=True)
    (folder / "thesis.tex").write_text("\\documentclass{article}\n")
    (folder / "sub" / "data.csv").write_text("t,psi\n0,0.1\n")
    return folder


def _ours_with_an_extra_file(tmp_path: Path) -> Path:
    folder = tmp_path / "generated"
    shutil.copytree(COMMITTED, folder)
    (folder / "c" / "my_notes.txt").write_text("tuning notes\n")
    return folder


def _checkout(tmp_path: Path) -> Path:
    folder = tmp_path / "project"
    (folder / ".git").mkdir(parents=True)
    (folder / "README.md").write_text("# mine\n")
    return folder


def _a_file(tmp_path: Path) -> Path:
    path = tmp_path / "file.txt"
    path.write_text("keep me\n")
    return path


REFUSED = {
    "empty path": (lambda tmp: "", "empty"),
    "current folder": (lambda tmp: ".", "current folder"),
    "home": (lambda tmp: str(tmp / "users" / "me"), "home folder"),
    "parent of home": (lambda tmp: str(tmp / "users"), "home folder"),
    "checkout": (lambda tmp: str(_checkout(tmp)), "checkout"),
    "a file": (lambda tmp: str(_a_file(tmp)), "is a file"),
    "under a file": (lambda tmp: str(_a_file(tmp) / "out"), "is a file"),
    "a user's folder": (lambda tmp: str(_foreign(tmp)), "not written by twr-symbolic"),
    "ours, plus a user's file": (lambda tmp: str(_ours_with_an_extra_file(tmp)), "my_notes.txt"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_regeneration_refuses_a_target_it_did_not_write(case, tmp_path, monkeypatch, capsys):
    """Exit 2 with one line, before any stage runs, and every file as it was."""
    home = tmp_path / "users" / "me"
    home.mkdir(parents=True)
    (home / "notes.txt").write_text("mine\n")
    monkeypatch.setenv("HOME", str(home))
    work = tmp_path / "work"
    shutil.copytree(COMMITTED, work / "generated")  # the current folder holds our output
    monkeypatch.chdir(work)
    make, culprit = REFUSED[case]
    out = make(tmp_path)
    before = _tree(tmp_path)
    started = time.perf_counter()
    assert cli.main(["regenerate", "--generated", out]) == 2
    assert culprit in _one_error(capsys)
    assert time.perf_counter() - started < 2.0, "refused before the derivation"
    assert _tree(tmp_path) == before


def test_an_older_output_without_the_marker_is_still_ours(copy):
    (copy / generated.MARKER).unlink()
    assert generated.is_generated(copy)
    assert generated.foreign_files(copy) == []
    (copy / "manifest.json").write_text("{}")  # no note: not ours any more
    assert not generated.is_generated(copy)


@pytest.mark.slow
def test_an_empty_folder_is_filled(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    regenerate.regenerate("paper", out, log=lambda _: None)
    assert _tree(out) == _tree(COMMITTED)


# Run in a subprocess: regeneration into OUT with the second rename of the swap
# (staging -> target) replaced by a hard exit, as a power cut would leave it.
CRASH_MID_SWAP = textwrap.dedent(
    """
    import os, sys
    from twr_symbolic.codegen import regenerate
    real = os.replace
    def replace(src, dst):
        if ".staging-" in str(src):
            os._exit(9)
        return real(src, dst)
    os.replace = replace
    regenerate.regenerate("paper", sys.argv[1], log=lambda _: None)
    """
)


@pytest.mark.slow
def test_a_crash_between_the_renames_is_recovered_by_the_next_run(copy, tmp_path):
    crashed = subprocess.run([sys.executable, "-c", CRASH_MID_SWAP, str(copy)], check=False)
    assert crashed.returncode == 9
    assert not copy.exists()
    previous = tmp_path / ".generated.previous"
    assert _tree(previous) == _tree(COMMITTED)  # the old tree, intact, aside
    with pytest.raises(generated.GeneratedError, match="interrupted regeneration"):
        generated.artefacts(copy)
    stale = tmp_path / ".generated.staging-999999999-x"  # of a process that is gone
    stale.mkdir()
    lines: list[str] = []
    regenerate.regenerate("paper", copy, log=lines.append)
    assert any("restored" in line for line in lines)
    assert _tree(copy) == _tree(COMMITTED)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["generated"]


@pytest.mark.slow
@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_during_regeneration_removes_the_staging(signum, status, copy, tmp_path):
    with interruptible(
        [sys.executable, "-m", "twr_symbolic", "regenerate", "--generated", str(copy)],
        stderr=subprocess.PIPE,
        text=True,
    ) as process:
        for line in process.stderr:
            if "equations of motion" in line:  # staging exists, the design is running
                break
        assert [p.name for p in tmp_path.iterdir() if "staging" in p.name]
        process.send_signal(signum)
        rest = process.stderr.read()
        assert process.wait(timeout=60) == status
    assert rest.strip().splitlines()[-1].startswith("twr-symbolic: ")
    assert "Traceback" not in rest
    assert sorted(p.name for p in tmp_path.iterdir()) == ["generated"]
    assert _tree(copy) == _tree(COMMITTED)


# --- artefacts are checked before use -------------------------------------------------------


def _flip(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset % len(data)] ^= 0x01
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("offset", [0, 17, 1000, -3])
def test_an_edited_function_file_is_refused_not_loaded(copy, offset):
    path = copy / "casadi" / "twr_plant_exact.casadi"
    _flip(path, offset)
    with pytest.raises(generated.GeneratedError, match=r"twr_plant_exact.casadi"):
        generated.load("twr_plant_exact", directory=copy)
    generated.load("twr_plant_paper", directory=copy)  # the others still load


def test_a_swapped_function_file_is_refused_and_its_name_checked(copy, monkeypatch):
    casadi = copy / "casadi"
    shutil.copy(casadi / "twr_plant_paper.casadi", casadi / "twr_plant_exact.casadi")
    with pytest.raises(generated.GeneratedError, match="does not match the manifest's hash"):
        generated.load("twr_plant_exact", directory=copy)
    # Even with the check of the content waived, the name and signature are checked.
    monkeypatch.setenv(generated.ALLOW_MODIFIED, "1")
    with (
        pytest.warns(generated.ModifiedArtefactWarning),
        pytest.raises(generated.GeneratedError, match="holds twr_plant_paper"),
    ):
        generated.load("twr_plant_exact", directory=copy)


def test_edited_default_gains_in_the_manifest_are_refused(copy, capsys):
    data = json.loads((copy / "manifest.json").read_text())
    data["default_inputs"]["twr_backstepping_pitch"]["c"] = [30.0, 15.0, 15.0, 15.0]
    (copy / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(generated.GeneratedError, match=r"manifest.json: its content"):
        generated.manifest(copy)
    with pytest.raises(generated.GeneratedError, match=r"manifest.json"):
        generated.load("twr_backstepping_pitch", directory=copy)


def test_edited_c_is_not_compiled(copy):
    source = copy / "c" / "twr_generated.c"
    source.write_text(source.read_text().replace("casadi_real a0", "casadi_real  a0", 1))
    with pytest.raises(generated.GeneratedError, match=r"twr_generated.c"):
        generated.load("twr_plant_exact", backend="c", directory=copy)
    generated.load("twr_plant_exact", directory=copy)  # the CasADi files are intact


def test_a_missing_file_is_named(copy):
    (copy / "casadi" / "twr_flat_map.casadi").unlink()
    with pytest.raises(generated.GeneratedError, match=r"twr_flat_map.casadi: missing"):
        generated.load("twr_flat_map", directory=copy)


def test_the_opt_out_is_explicit_and_recorded(copy, monkeypatch, capsys):
    data = json.loads((copy / "manifest.json").read_text())
    data["default_inputs"]["twr_backstepping_pitch"]["c"] = [12.0, 12.0, 12.0, 12.0]
    (copy / "manifest.json").write_text(json.dumps(data))
    monkeypatch.setenv(generated.ALLOW_MODIFIED, "1")
    with pytest.warns(generated.ModifiedArtefactWarning, match="manifest.json"):
        assert generated.manifest(copy)["default_inputs"]["twr_backstepping_pitch"]["c"][0] == 12
    assert generated.provenance(copy)["modified"] == ["manifest.json"]
    assert generated.provenance(copy)["verified"] is False
    assert generated.provenance(COMMITTED) | {"directory": None} == {
        "directory": None,
        "parameter_source": "paper",
        "input_hash": generated.manifest(COMMITTED)["input_hash"],
        "verified": True,
        "modified": [],
    }


def test_simulate_records_what_it_ran_on(capsys):
    assert cli.main(["simulate", "--duration", "0.2", "--engine", "c", "--json"]) == 0
    recorded = json.loads(capsys.readouterr().out)["artefacts"]
    assert recorded["verified"] is True and recorded["modified"] == []
    assert recorded["input_hash"] == generated.manifest()["input_hash"]


# --- the compile cache ------------------------------------------------------------------------


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """A fresh, empty compile cache, and a process that has loaded nothing from it."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("TWR_SYMBOLIC_CACHE", str(folder))
    monkeypatch.setenv("TWR_PLANTED_MARK", str(tmp_path / "planted-ran"))
    artefacts._LIBRARIES.clear()
    yield folder
    artefacts._LIBRARIES.clear()


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """A compile cache holding the committed artefacts' library (built once)."""
    folder = tmp_path_factory.mktemp("built") / "cache"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TWR_SYMBOLIC_CACHE", str(folder))
        artefacts._LIBRARIES.clear()
        generated.shared_library(COMMITTED)
        artefacts._LIBRARIES.clear()
    return folder


def _library(copy: Path, built: Path | None = None) -> Path:
    """The library of ``copy`` in the current cache (copied from ``built`` if given)."""
    if built is not None:
        shutil.copytree(built, generated.cache_directory())
    library = generated.shared_library(copy)
    artefacts._LIBRARIES.clear()  # as a new process would start
    return library


def _planted_library(tmp_path: Path) -> Path:
    source = tmp_path / "planted.c"
    source.write_text(PLANTED)
    out = tmp_path / "libplanted.so"
    subprocess.run(
        ["cc", "-shared", "-fPIC", str(source), "-o", str(out)], check=True, capture_output=True
    )
    return out


def test_the_cache_is_private(cache, copy):
    library = _library(copy)
    assert library.is_relative_to(cache)
    for folder in (cache, library.parent):
        assert folder.stat().st_mode & 0o777 == 0o700
    assert (library.parent / (library.name + ".sha256")).read_text().strip()


PLANTS = {
    "a library of the expected name": lambda lib, planted: shutil.copy(planted, lib),
    "a symbolic link": lambda lib, planted: (lib.unlink(), lib.symlink_to(planted)),
    "a library with a forged record": lambda lib, planted: (
        shutil.copy(planted, lib),
        lib.with_name(lib.name + ".sha256").write_text("0" * 64 + "\n"),
    ),
    "a truncated library": lambda lib, planted: lib.write_bytes(lib.read_bytes()[:4096]),
    "a corrupt library": lambda lib, planted: _flip(lib, 5000),
}


@pytest.mark.parametrize("entry", ["libtwr_generated.so", "twr_loop.o"])
@pytest.mark.parametrize("case", sorted(PLANTS))
def test_a_planted_or_damaged_entry_is_never_linked_nor_loaded(
    case, entry, cache, copy, tmp_path, built
):
    """The library, or one of the objects it is linked from."""
    _library(copy, built)
    (target,) = cache.rglob(entry)
    PLANTS[case](target, _planted_library(tmp_path))
    function = generated.load("twr_flat_map", backend="c", directory=copy)
    assert not (tmp_path / "planted-ran").exists(), "planted code ran"
    assert not target.is_symlink()
    z = np.array(function([0.0, 0.1, 0.0, 0.0])).ravel()
    expected = np.array(generated.load("twr_flat_map", directory=copy)([0.0, 0.1, 0.0, 0.0]))
    np.testing.assert_array_equal(z, expected.ravel())


UNTRUSTED = {
    "writable by others": (lambda folder: (folder.mkdir(), folder.chmod(0o777)), "writable"),
    "a symbolic link": (lambda folder: folder.symlink_to(folder.parent), "symbolic link"),
    "a file": (lambda folder: folder.write_text("x"), "not a folder"),
}


@pytest.mark.parametrize("case", sorted(UNTRUSTED))
def test_an_untrusted_cache_folder_is_refused(case, cache, copy, capsys):
    make, culprit = UNTRUSTED[case]
    make(cache)
    with pytest.raises(generated.CacheError, match=culprit):
        generated.shared_library(copy)
    status = cli.main(["simulate", "--engine", "c", "--duration", "0.1"])
    assert status == 2 and culprit in _one_error(capsys)


def test_a_cache_of_another_user_is_refused(cache, copy, monkeypatch):
    cache.mkdir(mode=0o700)
    monkeypatch.setattr(os, "getuid", lambda: os.stat(cache).st_uid + 1)
    with pytest.raises(generated.CacheError, match="belongs to user id"):
        generated.shared_library(copy)


def test_an_object_key_does_not_depend_on_where_its_folders_are(cache, tmp_path):
    """The same source and headers in the same -I order give one object, wherever the
    folders lie (here named so that sorting their paths would swap them)."""
    objects = []
    for first, second in (("z", "a"), ("a", "z")):
        root = tmp_path / f"{first}{second}"
        (root / first).mkdir(parents=True)
        (root / second).mkdir()
        (root / first / "one.h").write_text("#define ONE 1\n")
        (root / second / "two.h").write_text("#define TWO 2\n")
        source = root / "unit.c"
        source.write_text(
            '#include "one.h"\n#include "two.h"\nint unit(void) { return ONE + TWO; }\n'
        )
        objects.append(cache_module.compiled_object(source, [root / first, root / second]))
    assert objects[0] == objects[1]
    assert len(list(cache.rglob("unit.o"))) == 1


def test_the_compile_check_leaves_the_object_the_first_c_run_links(cache, tmp_path):
    """Regeneration compiles the generated C into the cache; the runtime's first build
    of that robot's library compiles only its own sources, and links."""
    out = tmp_path / "fresh"
    regenerate.regenerate("paper", out, log=lambda _: None)
    (made,) = cache.rglob("twr_generated.o")
    before = made.stat().st_mtime_ns
    library = generated.shared_library(out)
    assert made.stat().st_mtime_ns == before
    assert sorted(p.name for p in cache.rglob("*.o")) == sorted(
        ["twr_generated.o", *(f"{p.stem}.o" for p in artefacts.library_sources())]
    )
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(library)], capture_output=True,
                             text=True, check=True).stdout  # fmt: skip
    assert " T twr_flat_map\n" in symbols and " T twr_loop_run" in symbols


def test_an_existing_readable_cache_is_made_private(cache, copy):
    cache.mkdir(mode=0o755)
    cache.chmod(0o755)
    _library(copy)
    assert cache.stat().st_mode & 0o777 == 0o700


def test_cc_may_carry_arguments(cache, copy, monkeypatch):
    cc = shutil.which("cc")
    monkeypatch.setenv("CC", f"{cc} -pipe")
    assert compiler.compiler() == [cc, "-pipe"]
    function = generated.load("twr_flat_inverse", backend="c", directory=copy)
    assert np.array(function([1.0, 0, 0, 0])).shape == (4, 1)
    monkeypatch.setenv("CC", "no-such-compiler-xyz --flag")
    with pytest.raises(compiler.CompileError, match="no-such-compiler-xyz"):
        compiler.compiler()


# --- every failure is a message, every output valid --------------------------------------------


def test_a_tilt_past_the_fall_angle_is_a_fall_at_t_0():
    for engine in scenarios.ENGINES:
        run = scenarios.simulate("balance", psi0=2.0, engine=engine)
        assert (run.trajectory.status, run.trajectory.fell_at) == ("fell", 0.0)
        assert len(run.trajectory.v) == 0 and run.metrics["settling_time"] is None


def test_a_run_that_blows_up_is_valid_json_with_a_status(capsys):
    gains = (np.full(4, 1e5), np.array([20.0, 20.0]))
    for engine in scenarios.ENGINES:
        run = scenarios.simulate("balance", v_max=1e300, gains=gains, engine=engine)
        assert run.trajectory.status == "diverged"
        text = outputs.to_json(run.summary())
        assert "NaN" not in text and "Infinity" not in text
        assert json.loads(text)["final_state"][3] is None


def test_ctrl_c_is_one_line_and_status_130(tmp_path):
    with interruptible(
        [sys.executable, "-m", "twr_symbolic", "robustness", "--runs", "5000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    ) as process:
        time.sleep(2.0)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    assert process.returncode == 130
    assert err.strip() == "twr-symbolic: interrupted"


def test_a_closed_pipe_ends_quietly():
    result = subprocess.run(
        f"{sys.executable} -m twr_symbolic report | head -1",
        shell=True,
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.stdout.startswith("twr-symbolic")
    assert result.stderr == ""


@pytest.fixture
def default_signals():
    """Ctrl-C and SIGTERM at Python's default handling, as in a command at a terminal
    (a suite started in the background of a script ignores SIGINT)."""
    previous = {
        signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
        signal.SIGTERM: signal.signal(signal.SIGTERM, signal.SIG_DFL),
    }
    yield
    for signum, handler in previous.items():
        signal.signal(signum, handler)


def _swallowed_ctrl_c():
    """A Ctrl-C that lands where CasADi's bindings clear the exception (raised by the
    handler, caught and dropped, as they do while converting a call's arguments)."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1.0)  # the handler runs here
    except KeyboardInterrupt:
        pass


def test_a_ctrl_c_casadi_drops_is_raised_again_and_the_handlers_restored(default_signals):
    """Sent to a loop of CasADi calls on NumPy arrays, about half of the Ctrl-C are lost
    in the bindings; the record is kept, and the next check raises it again."""
    from twr_symbolic import errors

    with pytest.raises(KeyboardInterrupt), errors.terminate_raises():
        _swallowed_ctrl_c()
        errors.raise_if_interrupted()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    errors.raise_if_interrupted()  # the record ended with the command: nothing to raise


def test_a_fit_whose_ctrl_c_casadi_dropped_stops_at_its_next_iteration(default_signals):
    """The Gauss-Newton iterations check the record between steps."""
    from twr_symbolic import errors
    from twr_symbolic.identification import gauss_newton

    class Point:  # r = [w0 − 1, 10 (w1 − w0²)] (Rosenbrock's valley), c = w0 + w1 − 2
        def __init__(self, w):
            self.r = np.array([w[0] - 1.0, 10.0 * (w[1] - w[0] ** 2)])
            self.c = np.array([w[0] + w[1] - 2.0])
            self.jacobian = np.array([[1.0, 0.0], [-20.0 * w[0], 10.0]])
            self.gradient = self.jacobian.T @ self.r

        def hessian_diagonal(self):
            return np.sum(self.jacobian**2, axis=0)

        def solve(self, rhs_w, rhs_c, ridge):
            kkt = np.zeros((3, 3))
            kkt[:2, :2] = self.jacobian.T @ self.jacobian + np.diag(ridge)
            kkt[2, :2] = kkt[:2, 2] = 1.0
            solution = np.linalg.solve(kkt, np.concatenate([rhs_w, rhs_c]))
            return solution[:2], solution[2:]

    calls = []

    def linearize(w):
        calls.append(w.copy())
        if len(calls) == 2:
            _swallowed_ctrl_c()
        return Point(w)

    def evaluate(w):
        point = Point(w)
        return point.r, point.c

    start = np.array([-1.2, 1.0])
    assert gauss_newton.solve(evaluate, linearize, start, np.full(2, -10.0),
                              np.full(2, 10.0)).status == gauss_newton.CONVERGED  # fmt: skip
    calls.clear()
    with pytest.raises(KeyboardInterrupt), errors.terminate_raises():
        gauss_newton.solve(evaluate, linearize, start, np.full(2, -10.0), np.full(2, 10.0))
    assert len(calls) == 2


def test_a_command_whose_ctrl_c_casadi_dropped_exits_130_and_writes_nothing(
    tmp_path, monkeypatch, capsys, default_signals
):
    """Late but whole: the command stops before its file is written, with one line."""
    from twr_symbolic.cli import commands

    target = tmp_path / "out.md"

    def command(args):
        _swallowed_ctrl_c()
        outputs.write_text(target, "written after an interrupt\n")

    monkeypatch.setitem(commands.COMMANDS, "report", command)
    assert cli.main(["report"]) == 130
    assert capsys.readouterr().err.strip() == "twr-symbolic: interrupted"
    assert sorted(tmp_path.iterdir()) == []
