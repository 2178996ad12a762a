"""The paper's scenarios (§V, Figs. 2–5), their metrics, region of attraction, tuning.

========== ============================================================ =========
scenario   reference                                                    duration
========== ============================================================ =========
balance    upright, from an initial tilt ψ0 (default 0.1 rad)           3 s
sine       flat output y_d = 0.5 sin(2π·0.5 t) (Figs. 2–3)              8 s
yaw-ramp   φ_d = 0.5 t rad (Fig. 4)                                     5 s
xy         forward at 0.2 m/s (flat-output ramp) while φ_d = 0.5 t      12.6 s
           (Fig. 5: one circle of radius 0.4 m)
========== ============================================================ =========

The paper states neither the sine's amplitude and frequency nor the ramp's slope;
these are ours (``derivation/06_closed_loop_results.py``). The flat output is
y = c·x of eq. (23), c = [0.482, 1, 0, 0] for the ``paper`` preset, so a flat-output
ramp of slope c_θ · v / R drives forward at v.

Metrics (``metrics``): settling time to the 2 % band, steady-state error (mean over
the last 10 % of the run), overshoot, peak and RMS voltage, control energy. The
tracked signal is ψ for ``balance`` (band: 2 % of ψ0), the flat-output error for
``sine`` (2 % of the amplitude), the yaw error for ``yaw-ramp`` and ``xy`` (2 % of
the final φ_d).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .. import layout, parameters, physics
from ..design.lqr import lqr
from ..errors import SettingsError, number_setting
from ..runtime import artefacts, cloop
from ..runtime import loop as runtime
from ..runtime.loop import LoopSettings, Trajectory
from . import metrics, robots

__all__ = [
    "CONTACT_SCENARIOS",
    "EXCITATION",
    "IDENTIFICATION_SCENARIOS",
    "METRICS",
    "SCENARIOS",
    "Result",
    "equal_peak_tuning",
    "follows",
    "physics_run",
    "reference_path",
    "references",
    "region_of_attraction",
    "simulate",
    "tracked_signal",
]

SCENARIOS = ("balance", "sine", "yaw-ramp", "xy")
#: For identification (``twr-symbolic identify``): ``excitation`` balances while the flat
#: output and the heading follow multisines (:data:`EXCITATION`), so that a log of it
#: moves every parameter a fit determines; turning while tilting reaches the coupling
#: of pitch and yaw.
IDENTIFICATION_SCENARIOS = ("excitation",)
#: (amplitude, frequency [Hz], phase) of each sine: the flat output [rad], the heading [rad].
EXCITATION = {
    "flat": ((0.15, 0.23, 0.0), (0.08, 0.61, 1.1), (0.04, 1.37, 2.3), (0.02, 2.9, 0.4)),
    "heading": ((0.8, 0.17, 0.0), (0.4, 0.53, 1.9), (0.15, 1.21, 0.7)),
}
#: What contact adds, on a physics engine's plant only: the floor of each (MJCF options,
#: ``twr_symbolic.physics.mjcf``). ``slope``: balance from upright on a 0.05 rad (2.9°)
#: incline; ``step``: forward at ``FORWARD_SPEED`` into a 1 cm step 0.3 m ahead;
#: ``low-friction``: the X–Y motion on a floor of friction coefficient 0.2.
CONTACT_SCENARIOS: dict[str, dict[str, float]] = {
    "slope": {"slope": 0.05},
    "step": {"step_height": 0.01, "step_at": 0.3},
    "low-friction": {"friction": 0.2},
}
#: The paper scenario each contact scenario follows (reference, tracked signal, figure);
#: ``step`` drives straight ahead (the X–Y motion's forward ramp without the yaw ramp).
_FOLLOWS = {"slope": "balance", "step": "forward", "low-friction": "xy"}
#: What each metric is: (label, unit, definition). ``None`` ("—" in tables) where it
#: does not apply: no settling time, steady-state error or overshoot after a fall, and
#: no settling time when the tracked signal never left its 2 % band (a reference that
#: starts at the state: the yaw ramp, X–Y motion).
METRICS: dict[str, tuple[str, str, str]] = {
    "settling_time": (
        "settling time",
        "s",
        "the last time the tracked signal is outside its 2 % band",
    ),
    "steady_state_error": (
        "steady-state error",
        "rad",
        "mean |tracked signal| over the last 10 % of the run",
    ),
    "steady_state_error_percent": (
        "steady-state error",
        "%",
        "the steady-state error in % of the band's 100 %",
    ),
    "overshoot_percent": (
        "overshoot",
        "%",
        "largest excursion past zero against the initial error, in % of scale",
    ),
    "peak_voltage": ("peak voltage", "V", "max |v_l|, |v_r| over the run"),
    "rms_voltage": ("RMS voltage", "V", "root mean square of v_l and v_r over the run"),
    "control_energy": ("control energy", "V² s", "∫ (v_l² + v_r²) dt"),
}
_PSI, _PHI = layout.STATE.index("psi"), layout.STATE.index("phi")
#: The closed loops: the Python runtime over CasADi functions, or the plain-C loop.
ENGINES = ("python", "c")
DURATION = {
    "excitation": 30.0,
    "balance": 3.0, "sine": 8.0, "yaw-ramp": 5.0, "xy": 4 * np.pi,
    "slope": 5.0, "step": 5.0, "low-friction": 4 * np.pi,
}  # fmt: skip
DEFAULT_PSI0 = 0.1
SINE_AMPLITUDE, SINE_FREQUENCY = 0.5, 0.5  # flat output [rad], [Hz]
YAW_RATE = 0.5  # rad/s
FORWARD_SPEED = 0.2  # m/s


@dataclass
class Result:
    """A scenario run: its trajectory, its metrics and what the JSON reports."""

    scenario: str
    settings: LoopSettings
    trajectory: Trajectory
    metrics: dict
    tracked: np.ndarray  # the tracking error (or ψ) the metrics are computed on
    robots: dict  # the design's robot and the plant's (studies.robots.of_run)
    contact: dict | None = None  # a physics engine's plant: what the tyres did

    def summary(self) -> dict:
        """What ``--json`` prints: the robots, the ``loop`` (its period, voltage limit and
        motor driver), ``status``, ``fell_at``, ``metrics``, the final state, ``warnings``
        (a plant or hardware that is not the design's) and, with an
        estimator, ``estimation``: the RMS and peak of each estimate's error."""
        tr = self.trajectory
        estimation = metrics.estimation_errors(tr)
        return {
            "scenario": self.scenario,
            "controller": self.settings.controller,
            "plant": self.settings.plant,
            "estimator": self.settings.estimator,
            "robots": self.robots,
            "loop": {
                "sample_period": self.settings.sample_period,
                "v_max": self.settings.v_max,
                "driver": dataclasses.asdict(self.settings.driver),
            },
            "warnings": robots.warnings(self.robots),
            "status": tr.status,
            "fell_at": tr.fell_at,
            "metrics": self.metrics,
            "final_state": tr.x[-1].tolist(),
            "final_position": tr.position[-1].tolist(),
            **({"contact": self.contact} if self.contact is not None else {}),
            **({"estimation": estimation} if estimation is not None else {}),
        }


def flat_coefficients(directory=None) -> np.ndarray:
    """c of the flat output y = c·x, read off the generated twr_flat_map (first row of T)."""
    flat_map = artefacts.load("twr_flat_map", directory=directory)
    return np.array([float(flat_map(e)[0]) for e in np.eye(4)])


def _check_scenario(scenario: str) -> None:
    known = (*SCENARIOS, *CONTACT_SCENARIOS, *IDENTIFICATION_SCENARIOS)
    if scenario not in known:
        raise SettingsError(f"unknown scenario {scenario!r} (expected one of {', '.join(known)})")


def _multisine(t: np.ndarray, sines, derivatives: int) -> np.ndarray:
    """(n, derivatives) Σ A sin(w t + φ) and its derivatives (exact)."""
    out = np.zeros((len(t), derivatives))
    for amplitude, frequency, phase in sines:
        w = 2 * np.pi * frequency
        for k in range(derivatives):
            out[:, k] += amplitude * w**k * np.sin(w * t + phase + k * np.pi / 2)
    return out


def follows(scenario: str) -> str:
    """The paper scenario whose reference, tracked signal and figure ``scenario`` takes
    (itself, or ``forward`` for the straight run of ``step``)."""
    return _FOLLOWS.get(scenario, scenario)


def references(scenario: str, t: np.ndarray, params: Mapping[str, float], directory=None):
    """(yd, phid) of a scenario at the sample times t (exact derivatives).

    ``params`` by name (the reference of ``xy`` needs the wheel radius R).
    """
    _check_scenario(scenario)
    scenario = follows(scenario)
    t = np.asarray(t, dtype=float)
    yd = np.zeros((len(t), len(layout.PITCH_REFERENCE)))
    phid = np.zeros((len(t), len(layout.YAW_REFERENCE)))
    if scenario == "sine":
        w = 2 * np.pi * SINE_FREQUENCY
        for k in range(5):  # d^k/dt^k A sin(wt) = A w^k sin(wt + k π/2)
            yd[:, k] = SINE_AMPLITUDE * w**k * np.sin(w * t + k * np.pi / 2)
    if scenario in ("yaw-ramp", "xy"):
        phid[:, 0], phid[:, 1] = YAW_RATE * t, YAW_RATE
    if scenario == "excitation":
        yd[:] = _multisine(t, EXCITATION["flat"], yd.shape[1])
        phid[:] = _multisine(t, EXCITATION["heading"], phid.shape[1])
    if scenario in ("xy", "forward"):
        theta = layout.PITCH_STATE.index("theta")
        slope = flat_coefficients(directory)[theta] * FORWARD_SPEED / params["R"]
        yd[:, 0], yd[:, 1] = slope * t, slope
    return yd, phid


def reference_path(scenario: str, t: np.ndarray) -> np.ndarray | None:
    """The planar path [X_d, Y_d] (n, 2) [m] a scenario asks for (``xy``), else ``None``.

    Forward at ``FORWARD_SPEED`` while the heading turns at ``YAW_RATE``: a circle of
    radius v / ω through the origin.
    """
    scenario = follows(scenario)
    t = np.asarray(t, dtype=float)
    if scenario == "forward":
        return np.column_stack([FORWARD_SPEED * t, np.zeros_like(t)])
    if scenario != "xy":
        return None
    radius = FORWARD_SPEED / YAW_RATE
    return np.column_stack([radius * np.sin(YAW_RATE * t), radius * (1 - np.cos(YAW_RATE * t))])


def simulate(
    scenario: str = "balance",
    controller: str = "backstepping",
    plant: str = "exact",
    *,
    psi0: float | None = None,
    duration: float | None = None,
    backend: str = "casadi",
    engine: str = "python",
    params: Mapping[str, float] | None = None,
    gains: tuple[Sequence[float], Sequence[float]] | None = None,
    sample_period: float | None = None,
    substeps: int = runtime.DEFAULT_SUBSTEPS,
    v_max: float | None = None,
    sensors: runtime.Sensors | None = None,
    driver: runtime.Driver | None = None,
    estimator: str = "none",
    estimation: runtime.Estimation | None = None,
    directory=None,
    max_samples: int = runtime.MAX_SAMPLES,
) -> Result:
    """Run one scenario in closed loop and compute its metrics.

    Parameters
    ----------
    scenario, controller, plant
        See :data:`SCENARIOS`, :data:`runtime.CONTROLLERS`, :data:`runtime.PLANTS`.
    psi0
        Initial tilt [rad] (default 0.1 for ``balance``, 0 otherwise).
    duration
        [s]; default per scenario.
    backend
        Generated functions through ``"casadi"`` or the compiled ``"c"``.
    engine
        ``"python"`` (:func:`runtime.run`) or ``"c"`` (the plain-C loop).
    params
        The plant's parameters by name (a mapping, or
        :class:`twr_symbolic.parameters.Parameters`); default: those the artefacts
        were generated for.
    gains
        (pitch, yaw) gains; default: the recorded defaults of ``controller``.
    sample_period, v_max, driver
        The loop's period [s], the voltage limit [V] (the supply) and the motor driver
        (its PWM steps and deadband); default: the robot's, those the artefacts were
        designed for (:func:`twr_symbolic.runtime.artefacts.hardware`).
    sensors, estimator
        What the controller reads: the true state (``"none"``, with the sensors'
        quantization, noise and delay) or an estimator's estimate from the simulated
        sensors (:data:`layout.ESTIMATORS`; default: the robot's IMU and encoders);
        ``estimation`` its parameters and constants (default: as recorded,
        :func:`runtime.estimation`). A period, limit or IMU other than the design's is
        a mismatch run, and its result says so.
    max_samples
        The longest run accepted, in samples (default ``runtime.MAX_SAMPLES``).
    """
    designed = artefacts.hardware(directory)
    settings = LoopSettings(
        plant=plant,
        controller=controller,
        sample_period=designed.sample_period if sample_period is None else sample_period,
        substeps=substeps,
        v_max=designed.v_max if v_max is None else v_max,
        sensors=sensors or runtime.Sensors(imu=designed.sensors),
        estimator=estimator,
        driver=designed.driver if driver is None else driver,
    )
    sample_period = settings.sample_period
    _check_scenario(scenario)
    if scenario in CONTACT_SCENARIOS and plant not in layout.PHYSICS_PLANTS:
        raise SettingsError(
            f"the {scenario} scenario is about contact with the floor, which only a physics "
            f"engine's plant has: use plant {' or '.join(layout.PHYSICS_PLANTS)}"
        )
    if engine not in ENGINES:
        raise SettingsError(f"unknown engine {engine!r} (expected one of {', '.join(ENGINES)})")
    n = settings.samples(DURATION[scenario] if duration is None else duration, max_samples)
    if psi0 is None:
        psi0 = DEFAULT_PSI0 if scenario == "balance" else 0.0
    psi0 = number_setting("psi0", psi0, unit="rad")  # past ±π/2 it is a fall at t = 0
    nominal = design_parameters(directory)
    p = nominal if params is None else _by_name(params)
    gains = runtime.controller_gains(controller, directory) if gains is None else gains
    # The references are the design's: the controllers plan with its model.
    yd, phid = references(scenario, np.arange(n) * sample_period, nominal, directory)
    x0 = np.zeros(len(layout.STATE))
    x0[_PSI] = psi0
    contact = None
    if plant in layout.PHYSICS_PLANTS:
        trajectory, log = physics_run(
            x0, yd, phid, settings, params, gains, directory,
            CONTACT_SCENARIOS.get(scenario, {}), backend, estimation,
        )  # fmt: skip
        contact = log.summary()
    elif engine == "python":
        trajectory = runtime.run(
            x0, yd, phid, settings, p, gains, backend=backend, directory=directory,
            estimation=estimation,
        )  # fmt: skip
    else:
        trajectory = cloop.run(
            x0, yd, phid, settings, p, gains, directory=directory, estimation=estimation
        )
    tracked, scale = _tracked(scenario, trajectory, psi0, directory)
    return Result(
        scenario, settings, trajectory, _metrics(trajectory, tracked, scale), tracked,
        robots.of_run(directory, params, settings), contact,
    )  # fmt: skip


def physics_run(
    x0, yd, phid, settings, params, gains, directory, floor=None, backend="casadi",
    estimation=None,
):  # fmt: skip
    """A run on a physics engine's plant (``twr_symbolic.physics``, MuJoCo): its
    (trajectory, contact log). ``params``: the robot simulated, by name or as
    ``Parameters`` (``None``: the design's); ``floor``: the model's floor options."""
    if params is None:
        params = artefacts.robot(directory)  # the robot the controllers were designed for
    elif not isinstance(params, parameters.Parameters):
        params = parameters.from_mapping(params, source="the plant's parameters")
    floor = floor or {}
    return physics.run(
        x0, yd, phid, settings, params, gains, directory=directory, backend=backend,
        estimation=estimation, **floor,
    )  # fmt: skip


def design_parameters(directory=None) -> dict[str, float]:
    """The parameters the artefacts were generated for, by name."""
    return dict(artefacts.recorded(directory)["parameters"])


def _by_name(params) -> dict[str, float]:
    return dict(params.as_dict() if hasattr(params, "as_dict") else params)


def tracked_signal(
    scenario: str, tr: Trajectory, psi0: float, flat: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """The signal a scenario's metrics are computed on, and its scale (the 2 % band's 100 %).

    ψ for ``balance`` (scale ψ0), the flat-output error for ``sine`` (scale: the
    amplitude; ``flat`` = :func:`flat_coefficients`) and for ``step`` (scale: the final
    y_d), the yaw error otherwise (scale: the final φ_d).
    """
    n = len(tr.v)
    scenario = follows(scenario)
    if scenario == "balance":
        return tr.x[:n, _PSI], psi0 if psi0 else 1.0
    if scenario in ("sine", "forward", "excitation"):
        if flat is None:
            raise SettingsError(
                f"the {scenario} scenario's tracked signal needs flat (flat_coefficients())"
            )
        error = tr.x[:n, : len(flat)] @ flat - tr.yd[:, 0]
        if scenario == "sine":
            return error, SINE_AMPLITUDE
        if scenario == "excitation":
            return error, sum(amplitude for amplitude, _, _ in EXCITATION["flat"])
        return error, max(abs(tr.yd[-1, 0]), 1e-12) if n else 1.0
    final = YAW_RATE * DURATION[scenario] if n == 0 else max(abs(tr.phid[-1, 0]), 1e-12)
    return tr.x[:n, _PHI] - tr.phid[:, 0], final


def _tracked(scenario: str, tr: Trajectory, psi0: float, directory) -> tuple[np.ndarray, float]:
    tracks_flat = follows(scenario) in ("sine", "forward", "excitation")
    flat = flat_coefficients(directory) if tracks_flat else None
    return tracked_signal(scenario, tr, psi0, flat)


def _metrics(tr: Trajectory, tracked: np.ndarray, scale: float) -> dict:
    t = tr.t[: len(tracked)]
    h = tr.t[1] - tr.t[0] if len(tr.t) > 1 else 0.0
    outside = np.abs(tracked) > metrics.SETTLING_BAND * abs(scale)
    if tr.status != "ok" or len(t) < 2 or not np.any(outside):
        settling = None  # fell, too short, or never out of the band: nothing settles
    else:
        settling = metrics.settling_time(t, tracked, scale)
    upright = tr.status == "ok"  # a fallen run has no steady state, nor an overshoot
    sse = metrics.steady_state_error(t, tracked) if upright and len(t) > 1 else None
    return {
        "settling_time": settling,
        "steady_state_error": sse,
        "steady_state_error_percent": None if sse is None else float(100 * sse / abs(scale)),
        "overshoot_percent": metrics.overshoot(tracked, scale) if upright else None,
        "peak_voltage": metrics.peak(tr.v),
        "rms_voltage": metrics.rms(tr.v),
        "control_energy": metrics.control_energy(tr.v, h),
    }


def recovers(result: Result, tolerance: float = 0.01) -> bool:
    """Upright at the end of a balance run: no fall, |ψ| and |ψ̇| small."""
    x = result.trajectory.x[-1]
    return result.trajectory.status == "ok" and abs(x[1]) < tolerance and abs(x[3]) < 10 * tolerance


def region_of_attraction(
    controller: str,
    plant: str = "exact",
    *,
    resolution: float = 0.01,
    duration: float = 4.0,
    gains=None,
    **options,
) -> float:
    """The largest initial tilt [rad] the controller recovers within the voltage limit.

    Bisection on ψ0 in (0, π/2) to ``resolution``; assumes that whatever tilt is
    recovered, every smaller one is too (checked at the bracket ends only).
    """

    def ok(psi0: float) -> bool:
        run = simulate(
            "balance", controller, plant, psi0=psi0, duration=duration, gains=gains, **options
        )
        return recovers(run)

    low, high = 0.0, np.pi / 2
    if ok(high):
        return high
    while high - low > resolution:
        middle = (low + high) / 2
        low, high = (middle, high) if ok(middle) else (low, middle)
    return low


def equal_peak_tuning(
    target_peak: float,
    *,
    plant: str = "exact",
    psi0: float = DEFAULT_PSI0,
    engine: str = "c",
    directory=None,
) -> dict:
    """Both controllers tuned to the same peak voltage on the balance test.

    Backstepping: equal gains c_i = c (one number sets the error poles, see
    ``design``), bisected on c. LQR: Q = q·I, R = 1, bisected on log q; each K from
    SciPy's Riccati solver on the linear model the manifest records. Peak voltage grows
    monotonically with c and with q here; both are matched to 0.5 %. Each entry's
    ``peak_voltage`` is the peak reached: a target out of reach of c in [0.5, 200]
    (q in [1e-4, 1e6]) ends at the nearest end of that range, and says so there.
    """
    linear = artefacts.manifest(directory)["linear_model"]  # recorded by the design
    pitch_A, pitch_B = (np.array(linear[key], dtype=float) for key in ("pitch_A", "pitch_B"))
    n = len(pitch_A)
    _, yaw_default = runtime.controller_gains("backstepping", directory)
    _, lqr_yaw = runtime.controller_gains("lqr", directory)

    def peak_of(controller, gains):
        run = simulate(
            "balance", controller, plant, psi0=psi0, gains=gains, engine=engine,
            directory=directory,
        )  # fmt: skip
        return run.metrics["peak_voltage"] if run.trajectory.status == "ok" else np.inf

    def bisect(make_gains, controller, low, high):
        for _ in range(60):
            middle = np.sqrt(low * high)
            peak = peak_of(controller, make_gains(middle))
            if abs(peak - target_peak) < 0.005 * target_peak:
                break
            low, high = (middle, high) if peak < target_peak else (low, middle)
        return middle, make_gains(middle), peak

    c, bs_gains, bs_peak = bisect(
        lambda c: (np.full(n, c), yaw_default), "backstepping", 0.5, 200.0
    )
    q, lqr_gains, lqr_peak = bisect(
        lambda q: (lqr(pitch_A, pitch_B, q * np.eye(n), 1.0).K[0], lqr_yaw),
        "lqr",
        1e-4,
        1e6,
    )
    return {
        "target_peak_voltage": target_peak,
        "backstepping": {"c": float(c), "peak_voltage": float(bs_peak), "gains": bs_gains},
        "lqr": {"q": float(q), "peak_voltage": float(lqr_peak), "gains": lqr_gains},
    }
