"""The layout contract and the package's shape: one source for the seam, imports that
run one way, a runtime without SymPy, parameters read by name."""

from __future__ import annotations

import ctypes
import json
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from twr_symbolic import generated, layout
from twr_symbolic.runtime import artefacts, cloop
from twr_symbolic.studies import scenarios

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "generated"


def _defines(header: str) -> dict[str, str]:
    return dict(re.findall(r"^#define (\w+) (.+)$", header, re.M))


def test_the_c_header_is_the_layout():
    """twr_layout.h, parsed back, holds what twr_symbolic.layout says."""
    header = (COMMITTED / "c" / "twr_layout.h").read_text()
    defines = _defines(header)
    order = generated.parameter_order()
    assert int(defines["TWR_N_STATE"]) == len(layout.STATE)
    assert [int(defines[f"TWR_X_{n.upper()}"]) for n in layout.STATE] == list(range(6))
    assert int(defines["TWR_N_PARAMETERS"]) == len(order)
    assert all(int(defines[f"TWR_P_{name}"]) == i for i, name in enumerate(order))
    assert int(defines["TWR_N_LOOP_STATE"]) == len(layout.LOOP_STATE)
    real = re.fullmatch(r"\(\(casadi_real\)(\S+)\)", defines["TWR_FALL_ANGLE"])
    assert real is not None and float(real.group(1)) == layout.FALL_ANGLE
    assert int(defines["TWR_MAX_DELAY"]) == layout.MAX_DELAY
    assert defines["TWR_LOOP_STATE_NAMES"] == '"' + ",".join(layout.LOOP_STATE) + '"'
    plants = re.search(r"enum \{ (TWR_PLANT_\w+ = \d+(?:, TWR_PLANT_\w+ = \d+)*)", header)
    assert plants.group(1) == ", ".join(
        f"TWR_PLANT_{p.upper()} = {i}" for i, p in enumerate(layout.PLANTS)
    )
    fields = re.search(r"typedef struct \{(.*?)\} twr_loop_settings;", header, re.S).group(1)
    assert re.findall(r"(\w+); /\*", fields) == [f.name for f in layout.LOOP_SETTINGS]
    # The ctypes record of the binding is made from the same fields, in the same order.
    assert [name for name, _ in cloop._Settings._fields_] == [f.name for f in layout.LOOP_SETTINGS]
    assert ctypes.sizeof(cloop._Settings) > 0


def test_the_manifest_records_the_layout():
    recorded = generated.manifest()["layout"]
    assert recorded == json.loads(json.dumps(layout.manifest_section(generated.parameter_order())))


#: What the C runtime must not spell out: π, the fall angle, the parameter count and the
#: delay bound, hand-made parameter indices, the layout's widths and strides, an entry of
#: a layout array by its position (the IMU triples, the voltages, the slots of a call;
#: only a program's own arguments are indexed by number), and the IMU's full scales.
_SPELLED_OUT = (
    r"\b3\.14159", r"\b1\.5707", r"\b(?:20|64)\b", r"R_INDEX|W_INDEX",
    r"\[(?:5|6|8)\]", r"[*+] (?:3|4|5|6|8)\b",
    r"\b(?!argv\b|args\b)[A-Za-z_]\w*\[\d\]", r"34\.9065|156\.9",
)  # fmt: skip


def test_no_runtime_source_spells_out_the_layout():
    """No hand-typed strides, indices, π or delay bound left in the C runtime."""
    for path in (ROOT / "src/twr_symbolic/runtime/c").glob("*.[ch]"):
        text = path.read_text()
        for pattern in _SPELLED_OUT:
            assert not re.search(pattern, text), (path.name, pattern, re.search(pattern, text))


@pytest.mark.parametrize(
    "spelled",
    ["  error[1] = bias[1];", "  y[TWR_Y_ACC_X] += 0.5 * imu[2];", "  arg[0] = x;",
     "#define RANGE 34.906585039886593"],
)  # fmt: skip
def test_the_check_for_spelled_out_indices_can_fail(spelled):
    assert any(re.search(pattern, spelled) for pattern in _SPELLED_OUT)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("module", "line", "contract"),
    [
        ("runtime/loop.py", "import sympy  # the runtime loading SymPy", "load no SymPy"),
        ("layout.py", "from . import report  # a floor reaching up", "the floors of the pipeline"),
        ("codegen/c.py", "from ..runtime import cloop  # a sibling floor", "the floors"),
        ("model/lumped.py", "import casadi  # CasADi in the symbolic model", "load no CasADi"),
    ],
)  # fmt: skip
def test_the_import_contracts_hold_and_can_fail(tmp_path, module, line, contract):
    """lint-imports keeps the layers and the two bans on the package, and breaks on a copy
    with one forbidden import."""
    lint = Path(sys.executable).with_name("lint-imports")
    kept = subprocess.run([lint], cwd=ROOT, capture_output=True, text=True, check=False)
    assert kept.returncode == 0, kept.stdout
    assert "3 kept, 0 broken" in kept.stdout
    shutil.copytree(ROOT / "src", tmp_path / "src", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    with open(tmp_path / "src/twr_symbolic" / module, "a") as source:
        source.write(f"\n{line}\n")
    broken = subprocess.run(
        [lint], cwd=tmp_path, capture_output=True, text=True, check=False,
        env={"PYTHONPATH": str(tmp_path / "src"), "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    verdicts = " ".join(broken.stdout.split())  # a long name is wrapped
    verdict = re.search(rf"{contract}.*? (KEPT|BROKEN)", verdicts)
    assert broken.returncode != 0 and verdict.group(1) == "BROKEN", verdicts


WITHOUT_SYMPY = textwrap.dedent(
    """
    import sys, time
    sys.modules["sympy"] = None  # importing SymPy now fails
    start = time.perf_counter()
    import twr_symbolic.runtime
    print(f"{time.perf_counter() - start:.3f}")
    import numpy as np
    from twr_symbolic import cli, parameters
    from twr_symbolic.runtime import cloop, loop
    from twr_symbolic.studies import scenarios
    params = parameters.load(sys.argv[1])  # a parameter file, read without SymPy
    runs = [scenarios.simulate("balance", duration=0.3, engine=e, params=params)
            for e in ("python", "c")]
    assert np.array_equal(runs[0].trajectory.x, runs[1].trajectory.x)
    assert cli.main(["simulate", "--duration", "0.2", "--engine", "c"]) == 0
    assert "sympy" not in sys.modules or sys.modules["sympy"] is None
    """
)


@pytest.mark.slow
def test_the_runtime_and_the_studies_run_without_sympy(tmp_path):
    robot = tmp_path / "robot.toml"
    robot.write_text("[parameters]\nM = 0.7\n")
    run = subprocess.run(
        [sys.executable, "-c", WITHOUT_SYMPY, str(robot)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert float(run.stdout.split()[0]) < 5.0  # seconds to import the runtime


# Regenerates into OUT with the parameter order reversed (set before anything reads it).
REVERSED = textwrap.dedent(
    """
    import sys
    import twr_symbolic.layout as layout
    layout.PARAMETERS = tuple(reversed(layout.PARAMETERS))
    from twr_symbolic.codegen import regenerate
    regenerate.regenerate("paper", sys.argv[1], log=lambda _: None)
    """
)


@pytest.mark.slow
def test_a_permuted_parameter_order_gives_the_same_runs(tmp_path):
    """Artefacts whose p is in another order: the runtime reads parameters by name."""
    out = tmp_path / "reversed"
    subprocess.run([sys.executable, "-c", REVERSED, str(out)], check=True, capture_output=True)
    order = generated.parameter_order(out)
    assert order == tuple(reversed(generated.parameter_order()))
    plant = {p: dict(scenarios.design_parameters()) for p in ("nominal", "heavier")}
    plant["heavier"]["M"] *= 1.3
    for params in plant.values():
        for engine in scenarios.ENGINES:
            runs = [
                scenarios.simulate("xy", duration=1.0, engine=engine, params=params, directory=d)
                for d in (COMMITTED, out)
            ]
            np.testing.assert_allclose(
                runs[1].trajectory.x, runs[0].trajectory.x, rtol=0, atol=1e-12
            )
            np.testing.assert_allclose(
                runs[1].trajectory.position, runs[0].trajectory.position, rtol=0, atol=1e-12
            )


def test_a_manifest_whose_order_disagrees_with_its_functions_is_refused(tmp_path):
    """The order recorded in the manifest is checked against the functions' own inputs."""
    copy = tmp_path / "generated"
    shutil.copytree(COMMITTED, copy)
    info = json.loads((copy / "manifest.json").read_text())
    order = list(reversed(info["parameter_order"]))
    info["parameter_order"] = info["layout"]["parameters"] = order
    info["parameters"] = {name: info["parameters"][name] for name in order}
    info["manifest_hash"] = layout.manifest_digest(info)
    (copy / "manifest.json").write_text(json.dumps(info))
    with pytest.raises(artefacts.GeneratedError, match="input p of twr_plant_exact is"):
        artefacts.load("twr_plant_exact", directory=copy)


def test_every_package_ships_in_the_wheel():
    """The packages the build finds (pyproject.toml's find) hold every folder of the source
    with an __init__.py, and the C runtime's sources; no cache folder."""
    import tomllib

    from setuptools import find_namespace_packages

    root = Path(__file__).resolve().parents[1]
    found_by = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    rules = found_by["packages"]["find"]
    shipped = set(
        find_namespace_packages(
            str(root / rules["where"][0]), include=rules["include"], exclude=rules["exclude"]
        )
    )
    source = root / "src"
    packages = {
        ".".join(init.parent.relative_to(source).parts) for init in source.rglob("__init__.py")
    }
    assert packages | {"twr_symbolic.runtime.c"} == shipped


def _modules(package: Path) -> set[str]:
    """The modules and subpackages of a package folder (``__main__`` too, ``__init__`` not)."""
    return {
        path.stem if path.suffix == ".py" else path.name
        for path in package.iterdir()
        if (path.suffix == ".py" and path.stem != "__init__")
        or (path.is_dir() and (path / "__init__.py").is_file())
    }


PACKAGES = sorted(
    init.parent for init in (ROOT / "src" / "twr_symbolic").rglob("__init__.py")
)  # fmt: skip


@pytest.mark.parametrize("package", PACKAGES, ids=[p.name for p in PACKAGES])
def test_each_package_docstring_names_every_module_in_it(package):
    """The map a reader starts from: a package's docstring names each of its modules as
    ``name``, so that no module hides."""
    import ast

    docstring = ast.get_docstring(ast.parse((package / "__init__.py").read_text())) or ""
    named = set(re.findall(r"``(\w+)``", docstring))
    assert _modules(package) <= named, sorted(_modules(package) - named)


def test_the_loader_is_where_users_import_it_by_every_name():
    """``twr_symbolic.generated`` re-exports the loader's public names, all of them."""
    from twr_symbolic.runtime import artefacts as loader

    assert generated.__all__ == loader.__all__
    assert all(getattr(generated, name) is getattr(loader, name) for name in loader.__all__)
