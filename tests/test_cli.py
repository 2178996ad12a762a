"""The command line: which robot, named everywhere; every input checked; one vocabulary."""

from __future__ import annotations

import argparse
import json
import math
import shutil

import numpy as np
import pytest
from helpers import MUJOCO_INSTALL, TALL_ROBOT, require

from twr_symbolic import cli, generated, parameters
from twr_symbolic.studies import figures, scenarios

TALL = parameters.load(TALL_ROBOT)
PAPER = parameters.load("paper")


def _named(entry: dict, robot: parameters.Parameters) -> bool:
    return entry == {"source": robot.label, "parameter_hash": robot.digest()}


def _json(argv, capsys) -> dict:
    assert cli.main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


# --- which folder, which robot ---------------------------------------------------------------


def test_generated_names_the_folder_and_outputs_name_its_robot(tall_generated, capsys):
    run = _json(["simulate", "--generated", str(tall_generated), "--duration", "0.5"], capsys)
    assert _named(run["robots"]["designed_for"], TALL) and _named(run["robots"]["plant"], TALL)
    assert run["robots"]["same"] is True and run["warnings"] == []
    assert run["artefacts"]["directory"] == str(tall_generated.resolve())

    assert cli.main(["simulate", "--generated", str(tall_generated), "--duration", "0.5"]) == 0
    text = capsys.readouterr().out
    assert f"controllers designed for tall.toml ({TALL.digest()[7:19]}); plant: the same" in text


def test_the_environment_variable_names_the_folder(tall_generated, monkeypatch, capsys):
    monkeypatch.setenv(generated.GENERATED, str(tall_generated))
    run = _json(["simulate", "--duration", "0.3"], capsys)
    assert _named(run["robots"]["designed_for"], TALL)
    assert generated.robot().digest() == TALL.digest()
    assert scenarios.design_parameters() == TALL.as_dict()


def test_a_mismatch_run_names_both_robots_and_warns(tall_generated, capsys):
    argv = ["simulate", "--generated", str(tall_generated), "--plant-params", "paper"]
    assert cli.main([*argv, "--duration", "0.5", "--json"]) == 0
    out, err = capsys.readouterr()
    run = json.loads(out)
    assert _named(run["robots"]["designed_for"], TALL) and _named(run["robots"]["plant"], PAPER)
    assert run["robots"]["same"] is False
    warning = (
        f"the plant paper ({PAPER.digest()[7:19]}) is not the robot the controllers were "
        f"designed for, tall.toml ({TALL.digest()[7:19]}): this is a mismatch run"
    )
    assert run["warnings"] == [warning]
    assert err == f"twr-symbolic: warning: {warning}\n"


@pytest.mark.slow
def test_params_regenerate_the_folder_only_when_it_holds_another_robot(tmp_path, capsys):
    folder = tmp_path / "generated"
    shutil.copytree(generated.artefacts(), folder)
    argv = ["simulate", "--generated", str(folder), "--duration", "0.3"]
    assert cli.main([*argv, "--params", str(TALL_ROBOT)]) == 0
    err = capsys.readouterr().err
    assert f"regenerate: {folder} holds paper, not tall.toml" in err
    assert generated.robot(folder).digest() == TALL.digest()
    stamp = (folder / "manifest.json").stat().st_mtime_ns

    assert cli.main(argv) == 0  # without --params: the robot the folder holds
    assert cli.main([*argv, "--params", str(TALL_ROBOT)]) == 0  # current: nothing to do
    assert "regenerate:" not in capsys.readouterr().err
    assert (folder / "manifest.json").stat().st_mtime_ns == stamp

    assert cli.main([*argv, "--pitch-gains", "10,10,10,10"]) == 0  # another design option
    assert "with other design options" in capsys.readouterr().err
    assert generated.manifest(folder)["design"]["pitch_gains"] == [10.0] * 4


def test_an_unreadable_manifest_is_not_replaced_by_a_preset(tmp_path, capsys):
    folder = tmp_path / "generated"
    shutil.copytree(generated.artefacts(), folder)
    (folder / "manifest.json").write_text("{")
    assert cli.main(["simulate", "--generated", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "unreadable or incomplete, so the robot this folder holds is unknown" in err
    assert (folder / "manifest.json").read_text() == "{"


@pytest.mark.parametrize("kind", ["missing", "empty", "file"])
def test_a_folder_without_artefacts_is_refused_unless_a_robot_is_named(kind, tmp_path, capsys):
    folder = tmp_path / "mistyped"
    if kind == "empty":
        folder.mkdir()
    elif kind == "file":
        folder.write_text("notes\n")
    assert cli.main(["simulate", "--generated", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--generated {folder}: " in err
    assert ("is a file" if kind == "file" else "holds no generated artefacts") in err
    assert sorted(p.name for p in tmp_path.rglob("*")) == (
        [] if kind == "missing" else ["mistyped"]
    )


# --- every input checked ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--psi0", "nan"], "psi0 must be a finite number"),
        (["--psi0", "inf"], "psi0 must be a finite number"),
        (["--duration", "1e9"], "--max-duration"),
        (["--duration", "2", "--max-duration", "1"], "--max-duration"),
        (["--max-duration", "-1"], "max_duration"),
        (["--delay", "50", "--duration", "0.01"], "delay"),
        (["--delay", "50", "--duration", "0.01", "--engine", "python"], "delay"),
        (["--delay", "64"], "delay"),
        (
            ["--pitch-gains", "-1,15,15,15"],
            "pitch backstepping gain c_1 must be a finite number > 0",
        ),
        (["--yaw-gains", "20,-20"], "yaw backstepping gain c_2 must be a finite number > 0"),
        (["--lqr-q", "-1,1,1,1"], "pitch LQR: LQR weight Q must be positive semi-definite"),
        (["--plot", "/proc/no/such/folder"], "/proc/no/such/folder"),
        (["--plot", "figures/run.png"], "figures/run.png: a folder is expected"),
        (["--plant-params", "nope.toml"], "nope.toml"),
        (["--accel-bias", "0.1"], "--accel-bias: the simulated IMU is read by an estimator"),
        (["--estimator", "kalman", "--gyro-noise", "0.1"], "--gyro-noise-density"),
        (["--estimator", "ekf", "--encoder-counts", "0"], "counts ≥ 1"),
        (["--estimator", "kalman", "--imu-height", "1"], "imu_height must be in [0, H]"),
        (["--estimator", "kalman", "--gyro-noise-density", "-1"], "gyro_noise_density"),
        (["--estimator", "kalman", "--delay", "20", "--duration", "0.01"], "delay"),
    ],
)
def test_bad_simulation_input_is_one_line_and_status_2(argv, message, capsys):
    assert cli.main(["simulate", *argv]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("twr-symbolic: error: ")
    assert message in err


@pytest.mark.parametrize("engine", ["c", "python"])
def test_simulate_on_an_estimate_reports_its_error(engine, capsys):
    out = _json(["simulate", "--estimator", "kalman", "--engine", engine], capsys)
    assert out["estimator"] == "kalman" and out["status"] == "ok"
    errors = out["estimation"]
    assert set(errors) == {"psi", "psi_dot", "theta_dot", "gyro_bias"}
    assert 0 < errors["psi"]["rms"] < math.radians(0.2) and errors["psi"]["peak"] > 0
    worse = _json(["simulate", "--estimator", "kalman", "--accel-bias", "0.49"], capsys)
    assert worse["estimation"]["psi"]["rms"] > 10 * errors["psi"]["rms"]  # 50 mg: ~1°


def test_an_explicit_bound_allows_a_longer_run(capsys):
    argv = ["simulate", "--duration", "0.5", "--max-duration", "0.5", "--engine", "c"]
    assert cli.main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "ok"


def test_negative_numbers_in_list_options_reach_the_validator():
    args = cli.parser.build().parse_args(cli.parser.glued(["report", "--lqr-q", "-1,-2.5e-3,0,1"]))
    assert args.lqr_q == (-1.0, -2.5e-3, 0.0, 1.0)


def test_a_missing_matplotlib_is_named_with_its_install_command(monkeypatch, tmp_path, capsys):
    real = cli.commands.importlib.util.find_spec
    monkeypatch.setattr(
        cli.commands.importlib.util,
        "find_spec",
        lambda name: None if name == "matplotlib" else real(name),
    )
    for argv in (["demo", "--out", str(tmp_path / "demo")], ["simulate", "--plot", str(tmp_path)]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert "needs matplotlib: pip install 'twr-symbolic[notebooks]'" in err
    assert not (tmp_path / "demo").exists()


# --- questionable designs --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "warned"),
    [
        (["--lqr-q", "0,0,0,0"], "pitch LQR: a closed-loop pole at"),
        (["--pitch-gains", "1e3,1e3,1e3,1e3"], "pitch backstepping: its gain"),
        (["--yaw-gains", "1e4,1e4"], "yaw backstepping: its gain"),
    ],
)
def test_questionable_designs_are_warnings(argv, warned, capsys):
    report = _json(["report", *argv], capsys)
    assert any(w.startswith(warned) for w in report["warnings"]), report["warnings"]
    assert cli.main(["report", *argv]) == 0
    assert f"twr-symbolic: warning: {warned}" in capsys.readouterr().err


def test_the_default_design_has_no_warning(capsys):
    assert _json(["report"], capsys)["warnings"] == []


def test_zero_weights_give_a_pole_on_the_axis():
    """With Q = 0 the LQR leaves the open loop's stable poles and mirrors the unstable
    one; the free integrator θ stays at s = 0, which the warning reports."""
    from twr_symbolic.design import controllers

    design = controllers.design_controllers(PAPER, Q=[[0, 0, 0, 0]])
    open_loop = np.linalg.eigvals(design.linear.pitch_A)
    closed = np.sort_complex(design.lqr_pitch.closed_loop_poles)
    expected = np.sort_complex(-np.abs(open_loop.real) + 0j)
    np.testing.assert_allclose(closed, expected, atol=1e-6)


# --- the report and the vocabulary -----------------------------------------------------------


def test_the_report_prints_the_parameter_table_with_units(capsys):
    assert cli.main(["report", "--params", str(TALL_ROBOT)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith(f"the robot: tall.toml ({TALL.digest()[7:19]})")
    rows = {line.split()[0]: line.split() for line in lines[3 : 3 + len(parameters.NAMES)]}
    assert list(rows) == list(parameters.NAMES)
    for name, row in rows.items():
        assert float(row[1]) == pytest.approx(getattr(TALL, name), rel=1e-5)
        assert " ".join(row[2:]).startswith(parameters.UNITS[name])


def _options() -> dict[str, dict[str, argparse.Action]]:
    parser = cli.parser.build()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {
        name: {a.option_strings[0]: a for a in sub._actions if a.option_strings and a.help}
        for name, sub in commands.choices.items()
    }


def test_every_option_says_its_default():
    for command, options in _options().items():
        for flag, action in options.items():
            if isinstance(action, (argparse._StoreTrueAction, argparse._HelpAction)):
                continue
            assert "default" in action.help, (command, flag)


def test_one_name_means_one_thing_across_commands():
    """An option's help says the same before its default, wherever it appears."""
    meaning: dict[str, set[str]] = {}
    for options in _options().values():
        for flag, action in options.items():
            if not isinstance(action, argparse._HelpAction):
                meaning.setdefault(flag, set()).add(action.help.split(" (default")[0])
    differ = {flag: helps for flag, helps in meaning.items() if len(helps) > 1}
    assert differ == {}


# --- figures ---------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", scenarios.SCENARIOS)
def test_a_run_figure_has_its_reference_error_limits_units_and_robots(scenario, tall_generated):
    result = scenarios.simulate(
        scenario, "lqr", duration=1.0, engine="c", directory=tall_generated, params=PAPER
    )
    fig = figures.run_figure(result)
    axes = fig.axes
    labels = [ax.get_ylabel() for ax in axes] + [ax.get_xlabel() for ax in axes]
    assert all("[" in label for label in labels if label)  # every axis label has a unit
    lines = {line.get_label() for ax in axes for line in ax.get_lines()}
    reference = {"balance": "ψ = 0", "sine": "y_d", "yaw-ramp": "φ_d", "xy": "φ_d"}[scenario]
    assert reference in lines
    volts = next(ax for ax in axes if ax.get_ylabel() == "voltage [V]")
    limits = sorted(line.get_ydata()[0] for line in volts.get_lines()[-2:])
    assert limits == [-result.settings.v_max, result.settings.v_max]
    if scenario == "balance":  # its error would be ψ again: how far the axle rolled instead
        assert "axle travel X [m]" in labels
    else:
        assert any(ax.get_ylabel().startswith("error") for ax in axes)
    title = fig._suptitle.get_text()
    assert "designed for tall.toml" in title and "plant: paper" in title
    if scenario == "xy":
        assert {"reference path", "start", "end"} <= lines


# --- a physics engine's plant -----------------------------------------------------------------


@pytest.fixture
def mujoco():
    return require("mujoco", MUJOCO_INSTALL)


def test_mujoco_is_a_plant_of_simulate_with_what_the_tyres_did(mujoco, capsys):
    data = _json(
        ["simulate", "--plant", "mujoco", "--scenario", "xy", "--controller", "lqr"], capsys
    )
    assert data["plant"] == "mujoco" and data["status"] == "ok"
    contact = data["contact"]
    assert contact["samples"] == round(scenarios.DURATION["xy"] / 1e-3)
    assert contact["lift_off_samples"] == 0 and contact["max_slip"] < 1e-4  # rolls cleanly
    # ...and ends where the exact plant ends (the model is the same robot).
    exact = _json(["simulate", "--scenario", "xy", "--controller", "lqr"], capsys)
    gap = np.abs(np.subtract(data["final_position"], exact["final_position"])).max()
    assert gap < 1e-3


def test_the_contact_scenarios_show_what_no_form_has(mujoco, capsys):
    runs = {
        (scenario, controller): _json(
            ["simulate", "--plant", "mujoco", "--scenario", scenario, "--controller", controller],
            capsys,
        )
        for scenario in scenarios.CONTACT_SCENARIOS
        for controller in ("lqr", "backstepping")
    }
    step_at = scenarios.CONTACT_SCENARIOS["step"]["step_at"]
    # A 1 cm step: LQR stops against it, backstepping climbs it and drives on.
    assert runs["step", "lqr"]["final_position"][0] < step_at
    assert runs["step", "backstepping"]["final_position"][0] > step_at + 0.5
    assert runs["step", "backstepping"]["contact"]["lift_off_samples"] > 0
    # Friction 0.2: the first voltage steps make the tyres slide; backstepping falls.
    for controller in ("lqr", "backstepping"):
        assert runs["low-friction", controller]["contact"]["rolling_until"] < 0.01
    assert runs["low-friction", "lqr"]["status"] == "ok"
    assert runs["low-friction", "backstepping"]["status"] == "fell"
    # A 0.05 rad slope: both stay up, rolling without slip.
    for controller in ("lqr", "backstepping"):
        slope = runs["slope", controller]
        assert slope["status"] == "ok" and slope["contact"]["sliding_samples"] == 0


def test_a_contact_scenario_needs_the_physics_engine(capsys):
    assert cli.main(["simulate", "--scenario", "step"]) == 2
    assert "only a physics engine's plant has: use plant mujoco" in capsys.readouterr().err


def test_mjcf_writes_the_model_of_the_robot_named(mujoco, tmp_path, capsys):
    out = tmp_path / "box.xml"
    assert cli.main(["mjcf", "--params", "box", "--output", str(out)]) == 0
    box = parameters.load("box")
    assert f"mjcf: wrote {out} for box ({box.digest()[7:19]})" in capsys.readouterr().err
    model = mujoco.MjModel.from_xml_string(out.read_text())
    assert model.body("chassis").mass[0] == pytest.approx(box.M)
    assert cli.main(["mjcf", "--slope", "2"]) == 2
    assert "slope must be in [-0.5, 0.5] rad" in capsys.readouterr().err


def test_robustness_runs_on_the_physics_engine(mujoco, capsys):
    argv = ["robustness", "--plant", "mujoco", "--runs", "2", "--mismatch", "0"]
    data = _json([*argv, "--gyro-noise", "0", "--encoder-counts", "0", "--delay", "0"], capsys)
    assert data["settings"]["plant"] == "mujoco"
    assert all(row["upright"] == 1.0 for row in data["summary"])
