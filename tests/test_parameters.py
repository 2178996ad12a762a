"""Presets, TOML files and validation."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twr_symbolic import cli, parameters
from twr_symbolic.model import symbols
from twr_symbolic.parameters import NAMES, ParameterError


def test_table_i_preset_is_the_printed_table():
    p = parameters.load("table-i")
    assert (p.g, p.m, p.R, p.M, p.W, p.D, p.H) == (9.8, 0.03, 0.04, 0.6, 0.14, 0.04, 0.144)
    assert (p.J_m, p.R_m, p.K_b, p.K_t, p.n, p.f_m, p.f_w) == (
        1e-5, 6.69, 0.468, 0.317, 1.0, 0.0022, 0.0012,
    )  # fmt: skip
    assert p.J_w == pytest.approx(0.03 * 0.04**2 / 2, rel=1e-15)
    assert p.L == pytest.approx(0.072, rel=1e-15)
    assert p.J_psi == pytest.approx(0.6 * 0.072**2 / 3, rel=1e-15)
    assert p.J_phi == pytest.approx(0.6 * (0.14**2 + 0.04**2) / 2, rel=1e-15)


def test_paper_preset_differs_from_table_i_where_the_numbers_require():
    table, paper = parameters.load("table-i").as_dict(), parameters.load("paper").as_dict()
    changed = {k for k in NAMES if table[k] != paper[k]}
    assert changed == {"g", "f_w", "J_phi", "J_roll"}  # J_roll follows J_phi
    assert (paper["g"], paper["f_w"]) == (9.81, 0.0)
    assert paper["J_phi"] == pytest.approx(0.6 * (0.14**2 + 0.04**2) / 12, rel=1e-15)
    assert parameters.load().source == parameters.load("paper").source


def test_as_vector_follows_names():
    p = parameters.load("paper")
    vector = p.as_vector()
    assert vector.shape == (20,)
    assert [vector[NAMES.index(k)] for k in ("g", "M", "f_w")] == [9.81, 0.6, 0.0]
    assert np.array_equal(vector, [getattr(p, k) for k in NAMES])


def test_every_parameter_has_a_symbol_with_its_sign():
    assert list(symbols.SYMBOLS) == list(NAMES)
    assert symbols.SYMBOLS["M"].is_positive
    assert symbols.SYMBOLS["f_w"].is_nonnegative and not symbols.SYMBOLS["f_w"].is_positive


def test_sparse_file_recomputes_derived_parameters(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text('preset = "table-i"\n[parameters]\nM = 0.8\nH = 0.2\n')
    p = parameters.load(path)
    assert (p.M, p.H, p.g) == (0.8, 0.2, 9.8)
    assert p.L == pytest.approx(0.1, rel=1e-15)
    assert p.J_psi == pytest.approx(0.8 * 0.1**2 / 3, rel=1e-15)
    assert p.J_phi == pytest.approx(0.8 * (0.14**2 + 0.04**2) / 2, rel=1e-15)


def test_given_derived_parameter_is_kept(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text("[parameters]\nJ_psi = 0.002\nL = 0.05\n")
    p = parameters.load(path)
    assert (p.J_psi, p.L, p.g) == (0.002, 0.05, 9.81)


def test_empty_file_is_the_default_preset(tmp_path):
    path = tmp_path / "empty.toml"
    path.write_text("")
    assert np.array_equal(parameters.load(path).as_vector(), parameters.load().as_vector())


BAD_FILES = {
    "negative": ("[parameters]\nM = -0.6\n", "'M'", "> 0"),
    "zero": ("[parameters]\nR = 0\n", "'R'", "> 0"),
    "negative_friction": ("[parameters]\nf_w = -1e-3\n", "'f_w'", ">= 0"),
    "nan": ("[parameters]\nm = nan\n", "'m'", "finite"),
    "inf": ("[parameters]\nK_t = inf\n", "'K_t'", "finite"),
    "text": ('[parameters]\nW = "wide"\n', "'W'", "number"),
    "bool": ("[parameters]\nn = true\n", "'n'", "number"),
    "unknown_name": ("[parameters]\nmass = 1.0\n", "'mass'", "unknown parameter"),
    "unknown_preset": ('preset = "nxt"\n', "'nxt'", "unknown preset"),
    "preset_not_string": ("preset = 3\n", "'preset'", "string"),
    "unknown_key": ("[parametres]\nM = 1\n", "'parametres'", "unknown top-level key"),
    "not_a_table": ("parameters = 3\n", "'parameters'", "table"),
    "broken_toml": ("[parameters\nM = 1\n", "robot.toml", "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_exits_2_naming_the_culprit(case, tmp_path, capsys):
    text, culprit, rule = BAD_FILES[case]
    path = tmp_path / "robot.toml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=rule):
        parameters.load(path)
    assert cli.main(["report", "--params", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    message = captured.err.strip()
    assert message.count("\n") == 0, "one message"
    assert culprit in message and rule in message


@pytest.mark.parametrize(
    ("spec", "culprit"),
    [("nxtway", "unknown preset 'nxtway'"), ("missing.toml", "cannot read parameter file")],
)
def test_unknown_preset_or_missing_file_exits_2(spec, culprit, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["report", "--params", spec]) == 2
    assert culprit in capsys.readouterr().err


def test_bad_option_exits_2():
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["report", "--form", "approximate"])
    assert exit_info.value.code == 2


def test_console_module_reports_without_traceback(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text("[parameters]\nJ_m = -1\n")
    result = subprocess.run(
        [sys.executable, "-m", "twr_symbolic", "report", "--params", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "'J_m'" in result.stderr and ">= 0" in result.stderr


def test_replace_rejects_unknown_and_invalid():
    p = parameters.load()
    assert p.replace(K_b=0.0).K_b == 0.0
    with pytest.raises(ParameterError, match="unknown parameter 'Kb'"):
        p.replace(Kb=1.0)
    with pytest.raises(ParameterError, match="'g'"):
        p.replace(g=-math.inf)


def test_numbers_of_any_real_type_are_accepted_and_nothing_else():
    """Python and NumPy reals convert; booleans and strings do not, even where float() would."""
    for value in (0.7, 1, np.float32(0.5), np.float64(0.7), np.int64(2)):
        assert parameters.from_mapping({"M": value}).M == float(value)
    for value in (True, np.bool_(True), "0.7", None, [0.7], 1 + 0j):
        with pytest.raises(ParameterError, match="'M' must be a number"):
            parameters.from_mapping({"M": value})
        with pytest.raises(ParameterError, match="'M' must be a number"):
            parameters.load().replace(M=value)


@pytest.mark.parametrize(
    "name, value", [("H", 1e-6), ("H", 1e308), ("M", 1e-300), ("J_m", 1e-300), ("g", 1e12)]
)
def test_implausible_magnitudes_are_refused_with_the_range(name, value):
    low, high = parameters.PLAUSIBLE[name]
    with pytest.raises(ParameterError, match=f"'{name}'.*outside the plausible range") as info:
        parameters.from_mapping({name: value})
    assert f"[{low:g}, {high:g}] {parameters.UNITS[name]}" in str(info.value)


def test_a_huge_toml_integer_is_a_clean_error(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(f"[parameters]\nM = {10**400}\n")
    with pytest.raises(ParameterError, match=r"'M'.*must be finite"):
        parameters.load(path)


@pytest.mark.parametrize("preset", sorted(parameters.PRESETS))
@pytest.mark.parametrize("height", ["H", "L"])
def test_plausible_inputs_give_plausible_derived_values(preset, height):
    """The derivation rules cannot leave the plausible ranges from inside them (corners)."""
    inputs = ("m", "R", "M", "W", "D", height)
    for corner in itertools.product((0, 1), repeat=len(inputs)):
        values = {k: parameters.PLAUSIBLE[k][side] for k, side in zip(inputs, corner)}
        derived = parameters.from_mapping(values, preset=preset)  # validates every value
        if preset == "box":  # a homogeneous box about its centre
            expected = derived.M * (derived.D**2 + derived.H**2) / 12
        else:  # a rod of length 2L about its centre
            expected = derived.M * derived.L**2 / 3
        assert derived.J_psi == pytest.approx(expected, rel=1e-15)


def test_a_path_is_a_file_and_the_message_says_so(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ParameterError, match="a Path is read as a file; the preset is the string"):
        parameters.load(Path("paper"))
    assert parameters.load("paper").source == "preset 'paper'"
    with pytest.raises(ParameterError, match="expected a preset name or a TOML file path"):
        parameters.load(3)


def test_a_centre_of_mass_above_the_body_is_refused(tmp_path, capsys):
    path = tmp_path / "high.toml"
    path.write_text("[parameters]\nL = 0.3\nH = 0.2\n")
    with pytest.raises(ParameterError, match=r"L = 0.3 m above the axle, but the body is H = 0.2"):
        parameters.load(path)
    out = tmp_path / "generated"
    assert cli.main(["regenerate", "--params", str(path), "--out", str(out)]) == 2
    assert "centre of mass lies above the body" in capsys.readouterr().err
    assert not out.exists()


def test_inertias_no_body_of_that_size_could_have_are_named():
    """By hand: Table I's J_phi = M (W² + D²)/2 = 6.36e-3 exceeds the most a 0.6 kg body
    within 0.14 × 0.04 m can have, M ((W/2)² + (D/2)²) = 0.6 × 0.0053 = 3.18e-3."""
    assert parameters.inertia_warnings(parameters.load("paper")) == []
    assert parameters.inertia_warnings(parameters.load("box")) == []
    (j_phi, j_roll) = parameters.inertia_warnings(parameters.load("table-i"))
    assert j_phi.startswith("J_phi = 0.00636 kg m^2") and "= 0.00318 kg m^2" in j_phi
    assert j_roll.startswith("J_roll = 0.00636 kg m^2")
    rolled = parameters.from_mapping({"J_roll": 0.003})  # within its bound, not the others'
    (triangle,) = parameters.inertia_warnings(rolled)
    assert "exceeds J_psi + J_phi = 0.002097 kg m^2" in triangle


def test_report_says_which_values_came_from_the_preset(tmp_path, capsys):
    path = tmp_path / "robot.toml"
    path.write_text("[parameters]\nM = 0.8\nJ_phi = 0.01\n")
    origins = parameters.origins(path)
    assert (origins["M"], origins["g"], origins["J_psi"]) == ("file", "preset", "preset rule")
    assert cli.main(["report", "--params", str(path), "--generated", str(tmp_path / "g")]) == 0
    text = capsys.readouterr().out
    lines = {line.split()[0]: line for line in text.splitlines() if line.startswith("  ")}
    assert lines["g"].endswith("[preset]") and lines["J_psi"].endswith("[preset rule]")
    assert not lines["M"].endswith("]")
    assert "  warning: J_phi = 0.01 kg m^2 is more than a body of its mass and size" in text
