"""Evaluation helpers and example inputs shared by the tests."""

from __future__ import annotations

import importlib
import math
import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from twr_symbolic import layout, parameters, runtime
from twr_symbolic.sensor_settings import SensorSettings

#: A robot that is not the paper's: a heavier, taller body (the README's example).
TALL_ROBOT = Path(__file__).resolve().parents[1] / "examples" / "tall.toml"
#: A robot with its own electronics: 500 Hz, 7.4 V, an 8-bit PWM, 30:1 gear motors.
HOBBY_ROBOT = TALL_ROBOT.with_name("hobby.toml")


def shared_folder(tmp_path_factory, name: str, build) -> Path:
    """A folder of the session that every worker of the suite (``pytest -n``) shares,
    filled once by ``build(folder)``: the first worker to ask builds it while it holds
    a lock, the others wait for it and take it as it is."""
    import fcntl

    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the workers' temporary folders share it
    folder, done = root / name, root / f"{name}.done"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            folder.mkdir(exist_ok=True)
            build(folder)
            done.touch()
    return folder


def tree(directory: Path) -> dict[str, bytes]:
    """Every file under ``directory`` with its bytes (a symlink as its target)."""
    out = {}
    for path in sorted(directory.rglob("*")):
        key = str(path.relative_to(directory))
        if path.is_symlink():
            out[key] = b"-> " + os.readlink(path).encode()
        elif path.is_file():
            out[key] = path.read_bytes()
    return out


#: The generated sensors and estimators.
ESTIMATION = {
    layout.SENSORS_FUNCTION,
    *(name for e in layout.ESTIMATORS[1:] for name in layout.estimator_functions(e)),
}
#: The generated functions with no symbolic source of their own: checked against
#: their own references (test_estimation.py, test_estimators.py, test_drive.py).
OWN_REFERENCES = ESTIMATION | {layout.DRIVE_FUNCTION}


def _estimation_slot(function, slot: str, size: int, rng, params, n: int) -> np.ndarray | None:
    """Inputs an estimator sees (its recorded constants e, readings near upright, an EKF
    state whose covariance is the recorded P0), or None for the generic ones."""
    from twr_symbolic import generated

    if slot == "e":
        e = np.array(generated.manifest()["default_inputs"][function.name()]["e"])
        return np.tile(e[:, None], (1, n))
    if slot == "y":
        low = np.array([-1.0, -2.0, params.g - 1.0, -1.5, -1.5])
        return rng.uniform(low, low + np.array([2.0, 4.0, 2.0, 3.0, 3.0]), (n, size)).T
    if slot == "mount":
        return np.vstack([rng.uniform(0, params.H, n), rng.uniform(-params.D / 2, params.D / 2, n)])
    if slot == "z" and size > len(layout.ESTIMATE):  # the EKF: [z_hat, P's lower triangle]
        e = np.array(generated.manifest()["default_inputs"][function.name()]["e"])
        n_z = len(layout.ESTIMATE)
        P0 = e[-(n_z**2) :].reshape(n_z, n_z, order="F")
        lower = P0.T[np.triu_indices(n_z)]  # column by column (P0 is symmetric)
        z_hat = rng.uniform(-0.3, 0.3, (n_z, n))
        return np.vstack([z_hat, np.tile(lower[:, None], (1, n))])
    return None


def random_inputs(function, rng: np.random.Generator, params: parameters.Parameters, n: int):
    """n seeded random inputs per slot, as (size, n) arrays: states and references in
    ±1.5, gains c in (0.5, 30), state-feedback gains K in ±70, parameters ±50 % (and
    1e-5 ± 50 % for a parameter that is zero); for the estimators, what they see
    (:func:`_estimation_slot`)."""
    values = []
    for i in range(function.n_in()):
        name, size = function.name_in(i), function.size1_in(i)
        special = None
        if function.name() in ESTIMATION:
            special = _estimation_slot(function, name, size, rng, params, n)
        if special is not None:
            values.append(special)
        elif name == "p":
            # A zero (f_w, J_wd of the presets) would hide its terms: give it a value.
            base = np.where(params.as_vector() == 0, 1e-5, params.as_vector())
            values.append(base[:, None] * rng.uniform(0.5, 1.5, (size, n)))
        elif name == "c":
            values.append(rng.uniform(0.5, 30.0, (size, n)))
        elif name == "K":
            values.append(rng.uniform(-70.0, 70.0, (size, n)))
        else:
            values.append(rng.uniform(-1.5, 1.5, (size, n)))
    return values


def composite_inputs(name: str, load, rng, params, n):
    """Inputs of ``name`` and what its value must equal: (inputs, reference, its inputs).

    A ``_lumped`` plant or law takes k; k is computed by its generated source from
    random parameters or gains, and the reference is the full plant or law
    (``twr_<what>`` without the suffix) at those parameters or gains, so that the
    pair is checked against the symbolic full function, not against the lumping.
    """
    function = load(name)
    source = layout.lumped_source(name)
    if source is None:
        inputs = random_inputs(function, rng, params, n)
        return inputs, name, inputs
    full = name.removesuffix("_lumped")
    full_inputs = random_inputs(load(full), rng, params, n)
    k = evaluate_many(load(source), full_inputs[-1:])
    return [*full_inputs[:-1], k], full, full_inputs


def evaluate_many(function, inputs) -> np.ndarray:
    """All outputs stacked, (n_outputs_total, n), through ``function.map``."""
    n = inputs[0].shape[1]
    results = function.map(n)(*inputs)
    results = results if isinstance(results, tuple) else (results,)
    return np.vstack([np.array(r) for r in results])


def evaluate_sympy(symbols, expressions, inputs) -> np.ndarray:
    """The lambdified symbolic result on the same inputs, (n_outputs_total, n)."""
    f = sp.lambdify([list(s) for s in symbols], list(expressions), "numpy", cse=True)
    n = inputs[0].shape[1]
    rows = f(*[list(column) for column in inputs])
    return np.vstack([np.broadcast_to(np.asarray(r, dtype=float), (n,)) for r in rows])


def worst_relative_error(ours: np.ndarray, reference: np.ndarray) -> float:
    """max |ours − reference| / max(|reference|, 1): relative, absolute near zero."""
    return float(np.max(np.abs(ours - reference) / np.maximum(np.abs(reference), 1.0)))


#: How to install the physics engine the MuJoCo tests need.
MUJOCO_INSTALL = "pip install 'twr-symbolic[mujoco]' (make setup installs it)"
DASK_INSTALL = "pip install 'twr-symbolic[dask]' (make setup installs it)"


def require(module: str, install: str):
    """Import an optional dependency a test needs: skipped on a user's machine, saying
    how to install it; a failure in CI (``TWR_SYMBOLIC_CI`` set), where it must be there."""
    try:
        return importlib.import_module(module)
    except ImportError:
        message = f"{module} is not installed: {install}"
        if os.environ.get("TWR_SYMBOLIC_CI"):
            pytest.fail(message, pytrace=False)
        pytest.skip(message, allow_module_level=True)


#: The Debian packages of the cross toolchain and the emulator (``.ci/run`` installs them).
ARM_INSTALL = (
    "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm "
    "(Debian/Ubuntu; .ci/run installs them)"
)


def require_program(program: str, install: str) -> str:
    """The path of a program a test needs: skipped on a user's machine, saying how to
    install it; a failure in CI (``TWR_SYMBOLIC_CI`` set)."""
    import shutil

    path = shutil.which(program)
    if path is None:
        message = f"{program} is not installed: {install}"
        if os.environ.get("TWR_SYMBOLIC_CI"):
            pytest.fail(message, pytrace=False)
        pytest.skip(message)
    return path


def interruptible(argv: list[str], **popen) -> subprocess.Popen:
    """``argv`` started as from a terminal, with Ctrl-C and SIGTERM at their default
    handling: a suite started in the background of a script (``cmd &``) ignores SIGINT,
    and its children would inherit that and never see the test's Ctrl-C."""

    def defaults() -> None:
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, signal.SIG_DFL)

    return subprocess.Popen(argv, preexec_fn=defaults, **popen)


def loop_readings(run, settings, n):
    """The C loop's readings, rebuilt as it made them: the generated sensors at x_k under
    v_(k−1), its true gyro bias (recorded), its noise rows, the encoders in counts."""
    from twr_symbolic import generated, runtime

    p = generated.parameter_vector(generated.robot())
    sensors_f = generated.load(layout.SENSORS_FUNCTION, "c")
    k_of, plant = (generated.load(name, "c") for name in layout.lumped_names("twr_plant_exact"))
    k = np.array(k_of(p)).ravel()
    noise = settings.sensors.noise_rows(n, settings.sample_period, settings.estimator)
    mount = runtime.sensor_mount(settings.sensors)
    imu = settings.sensors.imu
    acc_bias = imu.accel_bias
    q = 2 * math.pi / 360
    held = np.where([s.endswith("_dot") for s in layout.STATE], 0.0, run.x[0])
    y0 = np.array(sensors_f(held, np.zeros(6), p, mount)).ravel()
    start = (
        [y0[0] + (imu.gyro_initial_bias + noise[0, 0]), y0[1] + (acc_bias + noise[0, 1]),
         y0[2] + (acc_bias + noise[0, 2])],
        int(np.floor(y0[3] / q + 0.5)), int(np.floor(y0[4] / q + 0.5)),
    )  # fmt: skip
    rows, v_before = [], np.zeros(2)
    for i in range(n):
        x = run.x[i]
        y = np.array(sensors_f(x, np.array(plant(x, v_before, k)).ravel(), p, mount)).ravel()
        bias = run.estimate[i, -1]
        imu_reading = [y[0] + (bias + noise[i + 1, 0]), y[1] + (acc_bias + noise[i + 1, 1]),
                       y[2] + (acc_bias + noise[i + 1, 2])]  # fmt: skip
        rows.append((np.floor(y[3:] / q + 0.5), imu_reading))
        v_before = run.v[i]
    return start, rows


def c_demo_settings(controller: str = "backstepping", estimator: str = "kalman"):
    """The loop ``twr_demo`` runs: the controller library on the exact plant with ideal
    sensors (no noise, no bias; encoders of 360 counts)."""
    ideal = SensorSettings(
        gyro_noise_density=0.0, gyro_bias_random_walk=0.0, gyro_initial_bias=0.0,
        accel_noise_density=0.0, accel_bias=0.0,
    )  # fmt: skip
    return runtime.LoopSettings(
        controller=controller, estimator=estimator, sensors=runtime.Sensors(imu=ideal)
    )


def simulated_board(x0, yd, phid, settings, gains, directory=None) -> dict:
    """The controller library on the simulated board (``twr_sim_run``) for the run the
    other engines take: the design robot's plant, the recorded design of ``directory``,
    the same noise. {"x", "v", "statuses"}."""
    import ctypes

    from twr_symbolic import generated, runtime
    from twr_symbolic.runtime import cloop

    real_p = ctypes.POINTER(ctypes.c_double)

    def pointer(array):
        return array.ctypes.data_as(real_p)

    settings_record = cloop.c_record("twr_loop_settings", layout.LOOP_SETTINGS)
    config_record = cloop.c_record("twr_controller_config", layout.CONTROLLER_CONFIG)
    lib = cloop.library(directory)
    lib.twr_sim_run.restype = ctypes.c_long
    n = len(yd)
    p = generated.parameter_vector(generated.robot(directory), directory)
    sensors = settings.sensors
    estimated = settings.estimator != "none"
    if estimated:
        chosen, noise, mount, bias = runtime.estimated_inputs(settings, p, n, directory)
        constants, counts = chosen.constants, sensors.estimated_counts()
    else:
        noise = sensors.noise_rows(n, settings.sample_period, "none")
        constants, counts = np.zeros(1), sensors.encoder_counts
        mount, bias = np.zeros(len(layout.MOUNT)), np.zeros(len(layout.SENSOR_BIAS))
    arrays = [np.ascontiguousarray(a, dtype=float) for a in (p, *gains, constants, mount, bias)]
    p, pitch, yaw, constants, mount, bias = arrays
    robot = settings_record(
        plant=layout.PLANTS.index(settings.plant), sample_period=settings.sample_period,
        substeps=settings.substeps, p=pointer(p), encoder_counts=counts, delay=sensors.delay,
        mount=pointer(mount), sensor_bias=pointer(bias), v_max=settings.v_max,
        pwm_steps=settings.driver.pwm_steps, deadband=settings.driver.deadband,
        internal_resistance=settings.driver.internal_resistance,
    )  # fmt: skip
    config = config_record(
        controller=layout.CONTROLLERS.index(settings.controller),
        estimator=layout.ESTIMATORS.index(settings.estimator), p=pointer(p),
        pitch_gains=pointer(pitch), yaw_gains=pointer(yaw),
        estimator_constants=pointer(constants) if estimated else None, encoder_counts=counts,
        sample_period=settings.sample_period, v_max=settings.v_max,
    )  # fmt: skip
    states, voltages = np.zeros((n + 1, len(layout.LOOP_STATE))), np.zeros((n, 2))
    yd, phid, x0 = (np.ascontiguousarray(a, dtype=float) for a in (yd, phid, x0))
    statuses, fell = np.zeros(n, dtype=ctypes.c_int), ctypes.c_int(0)
    done = lib.twr_sim_run(
        ctypes.byref(robot), ctypes.byref(config), ctypes.c_long(n), pointer(x0),
        pointer(yd), pointer(phid), pointer(np.ascontiguousarray(noise)), pointer(states),
        pointer(voltages), statuses.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), None,
        ctypes.byref(fell),
    )  # fmt: skip
    assert done == n and not fell.value, (done, n)
    return {"x": states[:, :6], "v": voltages, "statuses": statuses}
