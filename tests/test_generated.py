"""The committed ``generated/``: cross-backend agreement, C quality, drift, atomicity."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from helpers import (
    OWN_REFERENCES,
    composite_inputs,
    evaluate_many,
    evaluate_sympy,
    tree,
    worst_relative_error,
)

from twr_symbolic import __version__, cli, compiler, generated, layout, parameters
from twr_symbolic.codegen import c, regenerate, request
from twr_symbolic.compiler import CompileError
from twr_symbolic.design import controllers as design
from twr_symbolic.parameters import ParameterError

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "generated"
N_POINTS = 1000


@pytest.fixture(scope="module")
def manifest():
    return generated.manifest(COMMITTED)


_snapshot = tree  # every file with its bytes


# --- the committed artefacts -------------------------------------------------------------


def test_artefacts_are_found_and_listed(manifest):
    assert generated.artefacts() == COMMITTED  # the editable install maps the package data here
    assert generated.names() == list(manifest["functions"])
    # + lumped pairs (4 plants, 4 laws), the sensors, 3 estimator pairs, the driving commands
    assert len(manifest["functions"]) == 13 + 4 * 2 + 4 * 2 + 1 + 3 * 2 + 1
    for name in manifest["functions"]:
        assert (COMMITTED / "casadi" / f"{name}.casadi").is_file()


def test_every_backend_agrees_with_sympy(symbolic_sources, manifest, paper_params, rng):
    """SymPy (lambdify), serialized CasADi and compiled C: 1e-12 on 1000 points each.

    A lumped pair is checked as a whole against the full symbolic plant or law; every
    function computing k is the source of such a pair.
    """
    sources = set()
    for name in manifest["functions"]:
        if name in OWN_REFERENCES:
            continue  # against their own references (test_estimation.py, test_drive.py)
        if name in {layout.lumped_source(n) for n in manifest["functions"]}:
            sources.add(name)
            continue
        inputs, full, full_inputs = composite_inputs(
            name, generated.load, rng, paper_params, N_POINTS
        )
        reference = evaluate_sympy(*symbolic_sources[full], full_inputs)
        for backend in generated.BACKENDS:
            function = generated.load(name, backend=backend)
            if backend == "c" and full != name:  # k from the compiled source as well
                k = evaluate_many(generated.load(layout.lumped_source(name), "c"), full_inputs[-1:])
                inputs = [*inputs[:-1], k]
            worst = worst_relative_error(evaluate_many(function, inputs), reference)
            assert worst < 1e-12, f"{name} [{backend}]: worst relative error {worst:.2e}"
    assert len(sources) == 4 + 4  # k of the four plants and of the four laws with gains


def test_generated_backstepping_is_the_symbolic_law(paper_design, rng):
    """Including the reference-derivative terms: ∂u1/∂y_d⁽⁴⁾ = 1/b, ∂u2/∂φ̈_d = 1/b_yaw."""
    d = paper_design
    law_in_z = sp.lambdify(
        [list(design.FLAT_STATE), list(design.PITCH_REFERENCE), list(d.pitch.gains)],
        d.pitch.law,
        "numpy",
    )
    T = np.array(d.flat.T.evalf(17), dtype=float)
    for backend in generated.BACKENDS:
        u = generated.load("twr_backstepping_pitch", backend)
        for _ in range(200):
            x, yd, c = rng.uniform(-1, 1, 4), rng.uniform(-2, 2, 5), rng.uniform(1, 30, 4)
            expected = law_in_z(T @ x, yd, c)
            assert float(u(x, yd, c)) == pytest.approx(expected, rel=1e-12, abs=1e-9)
    yd = ca.SX.sym("yd", 5)
    u = generated.load("twr_backstepping_pitch")(ca.DM.zeros(4), yd, ca.DM([15] * 4))
    gain = float(ca.Function("g", [yd], [ca.jacobian(u, yd)[4]])(np.zeros(5)))
    assert gain == pytest.approx(1 / float(d.flat.b), rel=1e-12)
    phid = ca.SX.sym("phid", 3)
    u2 = generated.load("twr_backstepping_yaw")(ca.DM.zeros(2), phid, ca.DM([20, 20]))
    gain = float(ca.Function("g", [phid], [ca.jacobian(u2, phid)[2]])(np.zeros(3)))
    assert gain == pytest.approx(1 / float(d.linear.yaw_B[1, 0]), rel=1e-12)


def test_manifest_records_the_inputs(manifest, paper_params, paper_design):
    assert list(manifest["parameters"].values()) == paper_params.as_vector().tolist()
    assert manifest["parameter_order"] == list(parameters.NAMES)
    assert manifest["tools"] == {
        "twr-symbolic": __version__,
        "sympy": sp.__version__,
        "casadi": ca.__version__,
        "toolkit": request.toolkit_digest(),  # what this checkout's sources hash to
    }
    defaults = manifest["default_inputs"]
    assert defaults["twr_backstepping_pitch"]["c"] == list(design.DEFAULT_PITCH_GAINS)
    assert defaults["twr_backstepping_yaw"]["c"] == list(design.DEFAULT_YAW_GAINS)
    lqr_pitch = defaults["twr_state_feedback_pitch"]["K"]
    np.testing.assert_array_equal(lqr_pitch, paper_design.lqr_pitch.K[0])
    np.testing.assert_array_equal(manifest["linear_model"]["pitch_A"], paper_design.linear.pitch_A)
    for relative, digest in manifest["files"].items():
        assert hashlib.sha256((COMMITTED / relative).read_bytes()).hexdigest() == digest
    assert set(manifest["files"]) | {"manifest.json"} == set(_snapshot(COMMITTED))
    assert manifest["functions"]["twr_lqr_pitch"]["inputs"] == [
        {"name": "x", "size": 4},
        {"name": "yd", "size": 5},
    ]


def test_defaults_reproduce_the_fixed_gain_laws(manifest, rng):
    """twr_state_feedback_* with the recorded K is twr_lqr_*."""
    for axis, n, ref in (("pitch", 4, 5), ("yaw", 2, 3)):
        K = manifest["default_inputs"][f"twr_state_feedback_{axis}"]["K"]
        fixed, free = (
            generated.load(f"twr_lqr_{axis}"),
            generated.load(f"twr_state_feedback_{axis}"),
        )
        for _ in range(50):
            x, r = rng.uniform(-1, 1, n), rng.uniform(-1, 1, ref)
            assert float(free(x, r, K)) == pytest.approx(float(fixed(x, r)), rel=1e-13, abs=1e-13)


def test_headers_say_do_not_edit_and_document_each_function(manifest):
    header = (COMMITTED / "c" / "twr_generated.h").read_text()
    source = (COMMITTED / "c" / "twr_generated.c").read_text()
    for text in (header, source):
        assert text.startswith(c.BANNER)
    for name, entry in manifest["functions"].items():
        comment = header.index(f"/* {name}:(")
        declaration = header.index(f"int {name}(const casadi_real** arg")
        assert comment < declaration
        assert entry["doc"].split(";")[0].split()[0] in header[comment:declaration]
    # No dynamic allocation anywhere in the generated C.
    for word in ("malloc", "calloc", "realloc", "free("):
        assert word not in source


def test_loader_errors_name_the_problem(tmp_path):
    with pytest.raises(generated.GeneratedError, match="no generated function 'twr_nope'"):
        generated.load("twr_nope")
    with pytest.raises(ValueError, match="unknown backend 'fortran'"):
        generated.load("twr_plant_exact", backend="fortran")
    with pytest.raises(generated.GeneratedError, match="run `make regenerate-model`"):
        generated.load("twr_plant_exact", directory=tmp_path)


# --- C quality ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def evaluators(tmp_path_factory, manifest):
    """The test driver tests/c/evaluate.c over the generated C, double and float."""
    build = tmp_path_factory.mktemp("c")
    for name in ("twr_generated.c", "twr_generated.h"):
        shutil.copy(COMMITTED / "c" / name, build / name)
    shutil.copy(ROOT / "tests" / "c" / "evaluate.c", build / "evaluate.c")
    (build / "functions.inc").write_text("".join(f"F({n})\n" for n in manifest["functions"]))
    sources = [build / "evaluate.c", build / "twr_generated.c"]
    return {
        precision: compiler.compile_c(
            sources,
            build / f"evaluate_{precision}",
            shared=False,
            single_precision=precision == "float",
            extra_flags=[f"-I{build}", "-lm"],
        )
        for precision in ("double", "float")
    }


def _run_driver(executable: Path, calls: list[tuple[int, np.ndarray]]) -> np.ndarray:
    text = "".join(f"{i} " + " ".join(repr(float(v)) for v in values) + "\n" for i, values in calls)
    out = subprocess.run([executable], input=text, capture_output=True, text=True, check=True)
    return np.array([[float(v) for v in line.split()] for line in out.stdout.splitlines()])


def test_c_in_double_and_single_precision(evaluators, manifest, paper_params, rng):
    """The plain-C build (no CasADi) matches CasADi to 1e-12 in double, ~1e-5 in float.

    Float: 1e-4 = ~800 ulp. At parameters ±50 % the pitch block's determinant
    M11 M22 − M12² cancels up to ~3 digits, which float carries into θ̈ and ψ̈.
    Not the EKF's step: its covariance update is nearly singular (the accelerometer
    almost measures the disturbance) and float keeps no digit of some entries; a float
    build takes the steady-state Kalman filter.
    """
    for index, name in enumerate(manifest["functions"]):
        function = generated.load(name)
        inputs = composite_inputs(name, generated.load, rng, paper_params, 200)[0]
        expected = evaluate_many(function, inputs).T
        calls = [(index, np.concatenate([slot[:, k] for slot in inputs])) for k in range(200)]
        double = _run_driver(evaluators["double"], calls)
        single = _run_driver(evaluators["float"], calls)
        assert worst_relative_error(double, expected) < 1e-12, name
        if name != layout.estimator_functions("ekf")[1]:
            assert worst_relative_error(single, expected) < 1e-4, name


def test_strict_flags_reject_a_warning(tmp_path):
    """The compile check is real: an unused parameter fails the strict build."""
    bad = tmp_path / "bad.c"
    bad.write_text("int f(int unused);\nint f(int unused) { return 0; }\n")
    with pytest.raises(CompileError, match="unused"):
        compiler.compile_c([bad], tmp_path / "libbad.so")
    assert not (tmp_path / "libbad.so").exists()


# --- regeneration ------------------------------------------------------------------------


@pytest.mark.slow
def test_regeneration_reproduces_the_committed_artefacts(tmp_path, committed_generated):
    """Drift check: a stale generated/ fails here; a second run changes no byte.

    The comparison is with generated/ as the session found it: a command run by an
    earlier test may bring a stale folder up to date, which must not hide the drift.
    """
    out = tmp_path / "generated"
    lines: list[str] = []
    result = regenerate.regenerate("paper", out, log=lines.append)
    stale = "generated/ is stale: run make regenerate-model"
    assert _snapshot(out) == committed_generated, stale
    stages = [line.split(":")[1].split()[0] for line in lines[:-1]]
    assert stages[0] == "parameters" and "manifest" in stages
    assert set(result.stage_seconds) >= {"parameters", "design", "C compile check", "manifest"}
    regenerate.regenerate("paper", out, log=lines.append)
    assert _snapshot(out) == committed_generated
    assert sorted(p.name for p in tmp_path.iterdir()) == ["generated"]  # no staging left


@pytest.fixture
def target(tmp_path):
    out = tmp_path / "generated"
    shutil.copytree(COMMITTED, out)
    return out


def _assert_untouched(out: Path) -> None:
    assert _snapshot(out) == _snapshot(COMMITTED)
    assert sorted(p.name for p in out.parent.iterdir()) == ["generated"]


def test_invalid_parameters_leave_the_target_untouched(target, capsys):
    bad = target.parent / "bad.toml"
    bad.write_text("[parameters]\nM = -0.6\n")
    with pytest.raises(ParameterError, match="M"):
        regenerate.regenerate(bad, target, log=lambda _: None)
    bad.unlink()
    _assert_untouched(target)
    bad.write_text("[parameters]\nK_t = 0\n")
    status = cli.main(["regenerate", "--params", str(bad), "--generated", str(target)])
    bad.unlink()
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("twr-symbolic: error")]
    assert status == 2 and len(errors) == 1 and "not controllable" in errors[0]
    _assert_untouched(target)


def test_failure_in_a_late_stage_leaves_the_target_untouched(target, monkeypatch):
    def broken(*_args, **_kwargs):
        raise RuntimeError("injected failure while writing the manifest")

    monkeypatch.setattr(regenerate, "_manifest", broken)
    with pytest.raises(RuntimeError, match="injected"):
        regenerate.regenerate("paper", target, log=lambda _: None)
    _assert_untouched(target)


def test_c_that_does_not_compile_is_not_swapped_in(target, monkeypatch, capsys):
    real = c.c_sources

    def with_a_warning(functions):
        sources = real(functions)
        sources["twr_generated.c"] += "\nstatic int twr_unused_helper(int x) { return 0; }\n"
        return sources

    monkeypatch.setattr(c, "c_sources", with_a_warning)
    assert cli.main(["regenerate", "--generated", str(target)]) == 1
    assert "twr_unused_helper" in capsys.readouterr().err
    _assert_untouched(target)


@pytest.mark.slow
def test_a_users_parameter_file_gives_its_own_model(tmp_path):
    """Regenerate for another robot into --out and load from there."""
    robot = tmp_path / "robot.toml"
    robot.write_text('preset = "paper"\n[parameters]\nM = 0.9\nL = 0.1\n')
    out = tmp_path / "robot"
    assert cli.main(["regenerate", "--params", str(robot), "--generated", str(out)]) == 0
    ours = generated.manifest(out)
    assert ours["parameters"]["M"] == 0.9 and ours["parameter_source"] == "robot.toml"
    assert ours["input_hash"] != generated.manifest(COMMITTED)["input_hash"]
    d = design.design_controllers(parameters.load(robot))
    x = np.array([0.1, -0.05, 0.2, 0.3])
    u = generated.load("twr_lqr_pitch", "c", directory=out)(x, np.zeros(5))
    assert float(u) == pytest.approx(float((-d.lqr_pitch.K @ x)[0]), rel=1e-12)
    recorded = json.loads((out / "manifest.json").read_text())["default_inputs"]
    assert recorded["twr_state_feedback_pitch"]["K"] == d.lqr_pitch.K[0].tolist()


def _runtime_functions():
    """The functions the C runtime calls, as generated, and the generated header."""
    functions = {name: generated.load(name) for name in layout.runtime_calls()}
    return functions, (COMMITTED / "c" / f"{compiler.C_NAME}.h").read_text()


def _with_sizes(header: str, name: str, function: ca.Function) -> str:
    """``header`` with ``name``'s work sizes those CasADi's code generator gives ``function``."""
    generated_header = c.c_sources({name: (function, "")})[f"{compiler.C_NAME}.h"]
    for size in ("ARG", "RES", "IW", "W"):
        line = re.search(rf"#define {name}_SZ_{size} \d+", generated_header).group(0)
        header = re.sub(rf"#define {name}_SZ_{size} \d+", line, header)
    return header


def test_regeneration_refuses_a_function_the_c_runtime_would_call_wrongly():
    """The generated functions fit the calls of the C runtime; a step built from MX (CasADi
    gives it work memory and more argument pointers), one with an input missing, and a
    missing function are each refused, naming it."""
    functions, header = _runtime_functions()
    c.check_calls(functions, header)  # what regeneration wrote passes
    z, y, v, p, e = (ca.MX.sym(n, functions["twr_kalman_step"].nnz_in(i))
                     for i, n in enumerate(("z", "y", "v", "p", "e")))  # fmt: skip
    gain = ca.reshape(e[1:50], 7, 7)
    z_next = ca.mtimes(gain, z) + ca.sin(ca.mtimes(gain.T, z))
    with_work = ca.Function("twr_kalman_step", [z, y, v, p, e], [z_next, z_next],
                            ["z", "y", "v", "p", "e"], ["z_next", "x_hat"])  # fmt: skip
    worked = _with_sizes(header, "twr_kalman_step", with_work)
    assert re.search(r"twr_kalman_step_SZ_W [1-9]", worked)  # CasADi's code needs w
    with pytest.raises(c.CallError, match="twr_kalman_step needs 8 arg pointers; the C runtime "
                       "passes 5"):  # fmt: skip
        c.check_calls({**functions, "twr_kalman_step": with_work}, worked)
    only_work = re.sub(r"twr_kalman_step_SZ_W 0", "twr_kalman_step_SZ_W 12", header)
    with pytest.raises(c.CallError, match=r"twr_kalman_step needs work memory \(iw: 0, w: 12\)"):
        c.check_calls(functions, only_work)
    no_voltage = ca.Function("twr_kalman_step", [z, y, p, e], [z, z], ["z", "y", "p", "e"],
                             ["z_next", "x_hat"])  # fmt: skip
    with pytest.raises(c.CallError, match=r"has the inputs \(z, y, p, e\); the C runtime calls a "
                       r"step function with \(z, y, v, p, e\)"):  # fmt: skip
        c.check_calls({**functions, "twr_kalman_step": no_voltage}, header)
    del functions["twr_ekf_init"]
    with pytest.raises(c.CallError, match="calls twr_ekf_init"):
        c.check_calls(functions, header)


def test_touching_any_module_regeneration_imports_makes_the_folder_stale(tmp_path, monkeypatch):
    """The toolkit's hash covers the modules regeneration imports, found from the import
    graph (log_format, which writes twr_defaults.h's log lines, among them): a comment
    added to any of them changes it, and the folder is then stale; a module regeneration
    does not import (the command line's) leaves it as it is."""
    package = tmp_path / "twr_symbolic"
    shutil.copytree(ROOT / "src" / "twr_symbolic", package,
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    sources = request.shaping_sources(package)
    assert {"twr_symbolic.log_format", "twr_symbolic.layout", "twr_symbolic.design.estimators.ekf",
            "twr_symbolic.model.multibody", "twr_symbolic"} <= set(sources)  # fmt: skip
    assert not any(
        name.startswith(("twr_symbolic.cli", "twr_symbolic.runtime")) for name in sources
    )
    untouched = request.toolkit_digest(package)
    assert untouched == request.toolkit_digest()  # the copy hashes as the package
    for module, path in sources.items():
        text = path.read_text()
        path.write_text(text + "\n# touched\n")
        assert request.toolkit_digest(package) != untouched, module
        path.write_text(text)
    commands = package / "cli" / "commands.py"
    commands.write_text(commands.read_text() + "\n# touched\n")
    assert request.toolkit_digest(package) == untouched
    (package / "log_format.py").write_text(
        (package / "log_format.py").read_text() + "\n# touched\n"
    )
    monkeypatch.setattr(request, "toolkit_digest", lambda root=None: request._digest(package))
    wanted = request.request(None, None, COMMITTED)
    assert request.stale_because(wanted, COMMITTED).endswith("another version of the toolkit or "
                                                            "its tools")  # fmt: skip


# Regenerates into OUT without the compile check and prints the package's modules loaded.
LOADED = """
import sys
from twr_symbolic.codegen import regenerate
regenerate.regenerate("paper", sys.argv[1], compile_check=False, log=lambda _: None)
print(" ".join(sorted(m for m in sys.modules if m.startswith("twr_symbolic"))))
"""


@pytest.mark.slow
def test_the_hashed_modules_are_every_one_a_regeneration_loads(tmp_path):
    """The import graph read from the sources holds every module of the package that a
    regeneration actually loads (measured in a fresh process)."""
    run = subprocess.run([sys.executable, "-c", LOADED, str(tmp_path / "out")],
                         capture_output=True, text=True, check=True)  # fmt: skip
    loaded = set(run.stdout.split())
    assert "twr_symbolic.log_format" in loaded
    assert loaded <= set(request.shaping_sources()), sorted(loaded - set(request.shaping_sources()))
