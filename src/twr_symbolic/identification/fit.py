"""Fit a robot's parameters to its log: multiple-shooting output error, Gauss-Newton.

The model is the generated plant (``twr_plant_<form>``, x, v, p → ẋ) and sensors
(``twr_sensors``): from the state at the start of each shooting interval the plant is
integrated sample by sample (RK4, the logged voltages held over each sample) and the
readings predicted at every sample (the accelerometer under the voltages of the sample
before, as the log's rows were read) are compared with the logged ones, each weighted
by its sensor's noise (the encoders' by their quantization). The unknowns are the free
physical parameters (in logarithms, so they stay positive), the gyro's and the
accelerometer's offsets, and the state at each interval start; continuity joins the
intervals (:mod:`twr_symbolic.identification.shooting`). What a log determines are the
lumped parameters' ratios to K_t n / R_m (:mod:`twr_symbolic.model.identifiability`);
the fit reports them with their intervals too. (Fitting those ratios directly, without
the physical structure, ran into local minima where the coupling of pitch and yaw
vanished.)

Why multiple shooting: an unstable plant (an inverted pendulum, even balanced) makes a
simulation over the whole log diverge for a wrong guess, and a prediction-error method
would need the estimator's model to be right first. Short intervals keep each
prediction near the data. Why Gauss-Newton
(:mod:`twr_symbolic.identification.gauss_newton`) rather than a general NLP solver: an
output-error fit is a least-squares problem whose curvature JᵀJ needs first
derivatives only; its Jacobian is one dense block per interval, chained sample by
sample from the plant's own Jacobians, and its KKT system is banded: an iteration on a
30 s log at 1 kHz costs about a second on two cores, where IPOPT on the same problem
(CasADi's derivatives of the whole interval, its sparse solver) took 5–10 times as
long per iteration and could not be stopped cleanly. The states are fitted to the
guess's parameters first (a few iterations with the parameters held), which keeps the
first parameter steps from following states read off the sensors alone.

The confidence intervals come from the curvature at the optimum: with P the inverse of
the Gauss-Newton Hessian JᵀJ of the weighted residuals under the continuity constraints
(the KKT matrix), the estimates' covariance is P Jᵀ E[r rᵀ] J P, the IMU's share from
its residuals (white noise), the encoders' from their quantization (not white: it holds
while a wheel turns less than a count). A parameter held at the guess moves the
estimates as well: their sensitivity to each held parameter (the same KKT matrix, the
held parameter's columns on the right) widens the intervals by the held value's stated
uncertainty.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import layout, parameters
from ..errors import InputError
from ..runtime import artefacts
from ..runtime.log import Log
from . import gauss_newton
from .shooting import OFFSETS, Shooting

__all__ = ["OFFSETS", "ZERO_GUESS", "Fit", "accelerometer_tilt", "fit", "reference_index"]

#: The starting value of a parameter whose guess is 0 (a friction left out) [SI].
ZERO_GUESS = 1e-3
#: The lattice of the encoders' quantization-grid shifts for the intervals, per wheel.
QUANTIZATION_GRID = 14
#: Gauss-Newton iterations on the states alone, the parameters held at the guess.
HOLD_ITERATIONS = 4
_N_X = len(layout.STATE)
_N_Y = len(layout.MEASUREMENTS)
_Y = {name: i for i, name in enumerate(layout.MEASUREMENTS)}


@dataclass(frozen=True)
class Fit:
    """A fit's result.

    Attributes
    ----------
    form
        The plant form.
    names, estimate, std
        The fitted physical parameters, their estimates and standard deviations (SI),
        the held parameters' stated uncertainty included (``held_std``).
    values
        Every parameter (name → value): the guess with the estimates in.
    guess
        The parameter set the fit started from (the others stay at its values).
    k_names, reference, k
        The lumped parameters' names (``k_1`` …), the index of the reference
        (K_t n / R_m) and every k at the estimate. The ratios k_i / k_ref are what a
        log determines (:mod:`twr_symbolic.model.identifiability`).
    ratio_covariance
        Of log(k_i / k_ref) over the other k, from the estimates' (first order).
    offsets, offsets_std
        [gyro bias, acc_x offset, acc_z offset] and their standard deviations.
    residual_rms
        Per measurement (``layout.MEASUREMENTS``), the RMS of the residuals over their
        noise's standard deviation (about 1 when the model explains the log).
    sigma2
        The residuals' variance per degree of freedom (about 1 when the model explains
        the log; the intervals take the residuals as they are).
    correlation
        The estimates' correlation matrix.
    iterations, seconds, status
        Gauss-Newton's iterations, the wall time of the fit, and how it ended
        (``"converged"`` or why not: :mod:`twr_symbolic.identification.gauss_newton`).
    held
        Parameters a first fit found the log does not excite, held at the guess for
        this one (:func:`twr_symbolic.identification.identify.identify`).
    held_names, held_sensitivity
        The parameters held at the guess that move the estimates, and
        d log(estimate) / d log(held value) (estimates × held).
    held_std
        The held parameters' stated relative uncertainty (name → standard deviation of
        the value over the value), which the intervals include.
    objective
        ½ Σ r² of the weighted residuals at the estimate.
    starts
        When the fit was started again from elsewhere: (where from, objective) of each
        start, the best (this fit's) first.
    stages
        (what, iterations, seconds) of each stage: the states to the guess, the
        parameters, and any fit again (another start, without an unexcited parameter).
    linear
        For each estimate, whether it was fitted as itself (a parameter guessed 0,
        which may be 0: its interval is normal, cut at 0) rather than in logarithm.
    """

    form: str
    names: tuple[str, ...]
    estimate: np.ndarray
    std: np.ndarray
    values: dict
    guess: parameters.Parameters
    k_names: tuple[str, ...]
    reference: int
    k: np.ndarray
    ratio_covariance: np.ndarray
    offsets: np.ndarray
    offsets_std: np.ndarray
    residual_rms: np.ndarray
    sigma2: float
    correlation: np.ndarray
    iterations: int
    seconds: float
    status: str
    held: tuple[str, ...] = ()
    held_names: tuple[str, ...] = ()
    held_sensitivity: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    held_std: Mapping[str, float] = field(default_factory=dict)
    objective: float = math.nan
    starts: tuple[tuple[str, float], ...] = ()
    linear: tuple[bool, ...] = ()
    stages: tuple[tuple[str, int, float], ...] = ()

    @property
    def converged(self) -> bool:
        """Whether the iterations met their tolerances."""
        return self.status == gauss_newton.CONVERGED

    @property
    def ratio_indices(self) -> list[int]:
        """The k that the ratios are of (all but the reference)."""
        return [i for i in range(len(self.k)) if i != self.reference]

    def ratios(self) -> np.ndarray:
        """k_i / k_ref: the combinations the log determines."""
        return self.k[self.ratio_indices] / self.k[self.reference]

    def interval(self, level: float = 0.95) -> np.ndarray:
        """(n, 2) intervals of the estimates at ``level``, normal in their logarithm as
        they are fitted (always positive), or normal and cut at 0 (:attr:`linear`)."""
        z = _z(level)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            spread = z * self.std / self.estimate
            logarithmic = np.column_stack([self.estimate * np.exp(-spread),
                                           self.estimate * np.exp(spread)])  # fmt: skip
        linear = np.column_stack([np.maximum(self.estimate - z * self.std, 0.0),
                                  self.estimate + z * self.std])  # fmt: skip
        mask = np.zeros(len(self.names), bool) if not self.linear else np.array(self.linear)
        return np.where(mask[:, None], linear, logarithmic)

    def ratio_interval(self, level: float = 0.95) -> np.ndarray:
        """(n, 2) intervals of :meth:`ratios` at ``level`` (normal in their logarithm)."""
        spread = _z(level) * np.sqrt(np.clip(np.diag(self.ratio_covariance), 0, None))
        ratio = self.ratios()
        with np.errstate(over="ignore"):
            return np.column_stack([ratio * np.exp(-spread), ratio * np.exp(spread)])

    def conditional(self, threshold: float = 0.01) -> dict[str, list[tuple[str, float]]]:
        """For each estimate, the held parameters it depends on: (name, d log estimate /
        d log held) where that exceeds ``threshold`` in magnitude."""
        out = {}
        for i, name in enumerate(self.names):
            row = self.held_sensitivity[i] if len(self.held_names) else []
            out[name] = [(held, float(value)) for held, value in zip(self.held_names, row)
                         if abs(value) > threshold]  # fmt: skip
        return out


def _z(level: float) -> float:
    from scipy.stats import norm

    return float(norm.ppf(0.5 + level / 2))


def accelerometer_tilt(y: np.ndarray) -> np.ndarray:
    """The body's pitch ψ read off the accelerometer of readings ``y`` (rows in
    ``layout.MEASUREMENTS`` order): gravity's direction, atan2(−acc_x, acc_z) [rad]."""
    return np.arctan2(-y[:, _Y["acc_x"]], y[:, _Y["acc_z"]])


def _initial_states(log: Log, guess_p: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """A first guess of the state at each interval start, from the readings alone:
    ψ from the accelerometer, ψ̇ the gyro, θ and φ from the encoders, rates by
    differences."""
    y = log.readings()
    names = {name: i for i, name in enumerate(layout.PARAMETERS)}
    half_track = guess_p[names["W"]] / (2 * guess_p[names["R"]])
    psi = accelerometer_tilt(y)
    left, right = y[:, _Y["enc_l"]], y[:, _Y["enc_r"]]
    theta = (left + right) / 2 + psi
    phi = (right - left) / (2 * half_track)
    h = log.sample_period
    smooth = max(1, round(0.02 / h))
    kernel = np.ones(smooth) / smooth
    states = np.zeros((len(starts), _N_X))
    index = {name: i for i, name in enumerate(layout.STATE)}
    for name, signal in (("theta", theta), ("psi", psi), ("phi", phi)):
        smoothed = np.convolve(signal, kernel, mode="same")
        states[:, index[name]] = smoothed[starts]
        states[:, index[f"{name}_dot"]] = np.gradient(smoothed, h)[starts]
    states[:, index["psi_dot"]] = np.convolve(
        y[:, _Y["gyro_y"]] - np.median(y[:, _Y["gyro_y"]]), kernel, mode="same"
    )[starts]
    return states


def reference_index(form: str = "exact", directory=None) -> int:
    """The lumped parameter a fit holds at the guess: K_t n / R_m, the motor's torque
    per volt (the one the inputs multiply), found by its value's dependence on K_t, R_m."""
    k_of_p = artefacts.load(layout.lumped_names(layout.plant_function(form))[0], "casadi",
                            directory)  # fmt: skip
    order = list(artefacts.parameter_order(directory))
    p = ca.SX.sym("p", len(order))
    k = k_of_p(p)
    wanted = {order.index(name) for name in ("K_t", "n", "R_m")}
    for i in range(k.numel()):
        depends = {j for j in range(len(order)) if ca.depends_on(k[i], p[j])}
        if depends == wanted:
            return i
    raise InputError(f"the {form} plant has no lumped parameter K_t n / R_m to hold fixed")


def fit(
    log: Log,
    guess: parameters.Parameters,
    free: Sequence[str],
    *,
    form: str = "exact",
    interval: float = 0.02,
    directory=None,
    progress: Callable[[str], None] | None = None,
    max_iterations: int = 100,
    start: Mapping[str, float] | None = None,
    deadline: float | None = None,
    held_std: Mapping[str, float] | None = None,
) -> Fit:
    """Fit the parameters ``free`` (names of ``layout.PARAMETERS``) to ``log``.

    Parameters
    ----------
    log
        The robot's log (:mod:`twr_symbolic.runtime.log`).
    guess
        The starting point; the other parameters stay at its values.
    free
        The parameters to fit (:func:`twr_symbolic.model.identifiability.identifiability`
        says which can be), each kept positive, within a factor 1000 of its guess (or of
        ``ZERO_GUESS`` for a guess of 0) and within ``parameters.PLAUSIBLE``.
    form
        The plant form the fit uses (default ``exact``).
    interval
        The shooting interval [s].
    progress
        Called with a line of text every iteration.
    max_iterations
        Of Gauss-Newton, after the states' first fit.
    start
        Where the free parameters start (name → value; default the guess's): a fit of
        part of the log, for instance. Their bounds stay the guess's.
    deadline
        A ``time.perf_counter()`` value after which the iterations stop where they are
        (``Fit.status`` says so).
    held_std
        The relative standard deviation of held parameters' values (name → std / value):
        the intervals include what that uncertainty moves the estimates by.

    Raises
    ------
    InputError
        Unknown or repeated parameter names, a held uncertainty of a fitted or unknown
        parameter or not positive, a log shorter than two intervals.
    """
    names = tuple(free)
    order = list(artefacts.parameter_order(directory))
    unknown = [n for n in names if n not in order]
    if unknown or len(set(names)) != len(names) or not names:
        raise InputError(
            f"the parameters to fit must be distinct names of {', '.join(order)}; got "
            f"{', '.join(names) or 'none'}"
        )
    held_std = dict(held_std or {})
    for name, value in held_std.items():
        if name not in order or name in names:
            raise InputError(
                f"a held parameter's uncertainty names {name!r}, which is "
                + ("fitted" if name in names else "not a parameter")
                + f"; the held ones are {', '.join(n for n in order if n not in names)}"
            )
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise InputError(f"the uncertainty of {name} must be a positive number, got {value!r}")
    start_time = time.perf_counter()
    h = log.sample_period
    samples = max(1, round(interval / h))
    intervals = (log.n - 1) // samples
    if intervals < 2:
        raise InputError(f"the log is too short for two intervals of {interval:g} s")
    used = intervals * samples
    guess_p = artefacts.parameter_vector(guess, directory)
    index = [order.index(n) for n in names]
    # A parameter guessed 0 (a friction left out) may well be 0: it is fitted as
    # p / ZERO_GUESS, bounded below by 0; the others as log(p / guess), kept positive.
    linear = np.array([not guess_p[i] > 0 for i in index])
    initial = np.where(linear, ZERO_GUESS, guess_p[index])
    plausible = np.array([parameters.PLAUSIBLE[n] for n in names]) / initial[:, None]
    lower = np.where(linear, 0.0, np.maximum(np.log(plausible[:, 0]), -math.log(1e3)))
    upper = np.where(linear, np.minimum(plausible[:, 1], 1e3),
                     np.minimum(np.log(plausible[:, 1]), math.log(1e3)))  # fmt: skip

    std = log.sensors.measurement_std(h)  # the encoders' from their quantization
    silent = [name for name, value in zip(layout.MEASUREMENTS, std) if not value > 0]
    if silent:
        raise InputError(
            f"the log's sensors give {', '.join(silent)} no noise: the fit weights each "
            "reading by its noise; give the sensors' noise densities in the log's metadata"
        )
    y = log.readings()[:used]
    p_start = guess_p.copy()
    p_start[index] = initial
    problem = Shooting(
        artefacts.load(layout.plant_function(form), "casadi", directory),
        artefacts.load(layout.SENSORS_FUNCTION, "casadi", directory),
        h, samples, y, log.v[:used], std, p_start, index, log.sensors.mount(guess), linear,
    )  # fmt: skip
    x_start = _initial_states(log, guess_p, np.arange(intervals + 1) * samples)
    gyro0 = float(np.median(y[: min(used, 200), _Y["gyro_y"]]))
    ratio0 = np.ones(len(names))
    if start is not None:
        ratio0 = np.array([start.get(n, s0) for n, s0 in zip(names, initial)]) / initial
    with np.errstate(divide="ignore"):
        theta0 = np.where(linear, ratio0, np.log(ratio0))
    w0 = problem.pack(np.clip(theta0, lower, upper), [gyro0, 0.0, 0.0], x_start)
    lbw, ubw = np.full(problem.n_w, -np.inf), np.full(problem.n_w, np.inf)
    lbw[: len(names)], ubw[: len(names)] = lower, upper
    report = None
    if progress:

        def report(line):
            progress(f"{line} ({time.perf_counter() - start_time:.1f} s)")

    # The states first, to the guess's parameters: a state read off the sensors alone
    # would pull the first parameter steps anywhere.
    states = gauss_newton.solve(problem.evaluate, problem.linearize, w0, lbw, ubw,
                                parameters=len(names), hold=True, max_iterations=HOLD_ITERATIONS,
                                deadline=deadline)  # fmt: skip
    held_seconds = time.perf_counter() - start_time
    if report:
        report(f"the states to the guess: objective {states.objective:.6g}")
    result = gauss_newton.solve(problem.evaluate, problem.linearize, states.w, lbw, ubw,
                                parameters=len(names), max_iterations=max_iterations,
                                deadline=deadline, progress=report)  # fmt: skip
    w_opt = result.w
    point = problem.linearize(w_opt, every=True)
    return _statistics(
        problem, point, w_opt, log, y, std, names, order, held_std, guess, form, directory,
        iterations=states.iterations + result.iterations, status=result.status,
        objective=result.objective, seconds=time.perf_counter() - start_time,
        stages=(("the states to the guess", states.iterations, held_seconds),
                (f"{len(names)} parameters", result.iterations,
                 time.perf_counter() - start_time - held_seconds)),
    )  # fmt: skip


def _statistics(problem, point, w_opt, log, y, std, names, order, held_std, guess, form,
                directory, **run) -> Fit:  # fmt: skip
    """The estimates' covariance (see the module's description) and the :class:`Fit`."""
    n_theta, n_g, n_w, m = len(names), problem.n_global, problem.n_w, problem.intervals
    index = problem.free
    r_opt, used = point.r, len(y)
    sigma2 = float(r_opt @ r_opt / max(1, r_opt.size - (n_w - problem.n_c)))
    # A direction the log does not excite has no curvature: a tiny ridge keeps the
    # solve regular and gives it a huge variance instead of a meaningless one.
    ridge = 1e-10 * point.hessian_diagonal().max()
    unit = np.zeros((n_w, n_g))
    unit[np.arange(n_g), np.arange(n_g)] = 1.0
    inverse, _ = point.solve(unit, np.zeros((problem.n_c, n_g)), ridge)  # (n_w, n_g)
    # The estimates move with the residuals as P Jrᵀ r (P: the constrained inverse), so
    # their covariance is P Jrᵀ E[r rᵀ] Jr P. The IMU's noise is white: its share comes
    # from its residuals. An encoder's error is its quantization, a function of the
    # wheel's angle that stays put while the wheel turns less than a count, not white
    # noise: its share is that of the quantization of the fitted angles on grids
    # shifted by a fraction of a count, scaled up by the encoders' residuals where they
    # exceed the quantization (a model error). The ridge's share of P, σ² ridge P², is
    # what marks an unexcited direction.
    pulls = _pulls(point, inverse, n_g)  # (residuals, n_g)
    encoder = np.zeros((used, _N_Y), dtype=bool)
    encoder[:, [_Y["enc_l"], _Y["enc_r"]]] = True
    encoder = encoder.ravel()  # the residuals run sample by sample, y's order within
    imu_scores = (pulls * np.where(encoder, 0.0, r_opt)[:, None]).reshape(used, _N_Y, n_g)
    imu_scores = imu_scores.sum(axis=1)
    covariance = imu_scores.T @ imu_scores
    covariance += max(1.0, float(np.mean(r_opt[encoder] ** 2))) * _quantization_covariance(
        pulls[encoder],
        (r_opt * np.tile(std, used) + y.ravel())[encoder],
        log.sensors.encoder_quantum,
        std[_Y["enc_l"]],
    )
    covariance += sigma2 * ridge * inverse.T @ inverse
    # The held parameters: how each moves the estimates (d w / d log q = −K⁻¹ [Jrᵀ ∂r/∂q;
    # ∂c/∂q]), and the stated uncertainty's share of the covariance.
    held = [i for i in range(len(order)) if i not in index]
    ry_q = point.ry_p[..., held].reshape(m, -1, len(held))
    rhs_w = np.zeros((n_w, len(held)))
    per_block = np.einsum("mri,mrq->miq", point.block, ry_q)
    rhs_w[:n_g] = -per_block[:, :n_g].sum(axis=0)
    rhs_w[n_g : n_g + _N_X * m] = -per_block[:, n_g:].reshape(m * _N_X, len(held))
    rhs_c = -point.end_p[..., held].reshape(m * _N_X, len(held))
    moved, _ = point.solve(rhs_w, rhs_c, ridge)
    sensitivity = moved[:n_theta]  # d θ / d log q
    moves = np.abs(sensitivity).max(axis=0) > 1e-9
    held_names = tuple(order[i] for i, keep in zip(held, moves) if keep)
    sensitivity = sensitivity[:, moves]
    # First order: a relative error δq/q in a held value is δ log q.
    held_log_std = np.array([held_std.get(name, 0.0) for name in held_names])
    spread = sensitivity * held_log_std
    covariance[:n_theta, :n_theta] += spread @ spread.T
    std_all = np.sqrt(np.clip(np.diag(covariance), 0, None))
    theta_opt, linear = w_opt[:n_theta], problem.linear
    p_opt = problem.parameters(w_opt)  # the guess's values, the estimates in
    estimate = p_opt[index]
    # The standard deviations in p: w holds log p (std p = p std w) or p / p_start.
    std_p = np.where(linear, problem.p_start[index], estimate) * std_all[:n_theta]
    cov_theta = covariance[:n_theta, :n_theta]
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = cov_theta / np.outer(std_all[:n_theta], std_all[:n_theta])
    values = dict(zip(order, p_opt.tolist()))
    # The determined combinations, k_i / k_ref, and their covariance (first order), the
    # held parameters' stated uncertainty in (through the estimates and directly).
    k_of_p = artefacts.load(layout.lumped_names(layout.plant_function(form))[0], "casadi",
                            directory)  # fmt: skip
    reference = reference_index(form, directory)
    # The ratios in w's terms for the fitted parameters, in logarithms for the held.
    z = ca.SX.sym("z", len(order))
    p_of_z = ca.vertcat(*[
        problem.p_start[i] * (z[i] if linear[index.index(i)] else ca.exp(z[i])) if i in index
        else p_opt[i] * ca.exp(z[i]) for i in range(len(order))
    ])  # fmt: skip
    log_k = ca.log(k_of_p(p_of_z))
    log_ratio = ca.vertcat(*[log_k[i] - log_k[reference]
                             for i in range(log_k.numel()) if i != reference])  # fmt: skip
    z_opt = np.zeros(len(order))
    z_opt[index] = theta_opt
    ratio_jacobian = np.array(ca.Function("jk", [z], [ca.jacobian(log_ratio, z)])(z_opt))
    through = ratio_jacobian[:, index] @ sensitivity + ratio_jacobian[:, [
        order.index(name) for name in held_names]]  # fmt: skip
    ratio_covariance = ratio_jacobian[:, index] @ (
        cov_theta - spread @ spread.T) @ ratio_jacobian[:, index].T  # fmt: skip
    ratio_covariance += (through * held_log_std) @ (through * held_log_std).T
    per_signal = r_opt.reshape(-1, _N_Y).T
    k_opt = np.array(k_of_p(p_opt)).ravel()
    return Fit(
        form=form, names=names, estimate=estimate, std=std_p, linear=tuple(bool(b) for b in linear),
        values=values, guess=guess, k_names=tuple(f"k_{i + 1}" for i in range(len(k_opt))),
        reference=reference, k=k_opt, ratio_covariance=ratio_covariance,
        offsets=w_opt[n_theta:n_g], offsets_std=std_all[n_theta:n_g],
        residual_rms=np.sqrt(np.mean(per_signal**2, axis=1)), sigma2=sigma2,
        correlation=correlation, held_names=held_names, held_sensitivity=sensitivity,
        held_std={name: held_std[name] for name in held_names if name in held_std}, **run,
    )  # fmt: skip


def _pulls(point, inverse: np.ndarray, n_g: int) -> np.ndarray:
    """Jr P, block by block: (residuals, globals)."""
    m = point.intervals
    starts = inverse[n_g : n_g + _N_X * m].reshape(m, _N_X, n_g)
    per = np.einsum("mri,ig->mrg", point.block[..., :n_g], inverse[:n_g])
    per += np.einsum("mrx,mxg->mrg", point.block[..., n_g:], starts)
    return per.reshape(-1, n_g)


def _quantization_covariance(
    pulls: np.ndarray,
    angles: np.ndarray,
    quantum: float,
    std: float,
    grid: int = QUANTIZATION_GRID,
) -> np.ndarray:
    """E[δ δᵀ] of the estimates' error δ = pullsᵀ e / std from quantizing the
    encoders' ``angles`` (left, right alternating) to ``quantum``, each encoder on its
    own grid shifted by a fraction u of a count: the mean over a ``grid`` × ``grid``
    lattice of (u_l, u_r), the midpoints of equal cells (deterministic, and with less
    scatter than random draws)."""
    cells = (np.arange(grid) + 0.5) / grid
    right = np.arange(len(angles)) % 2 == 1
    scaled = angles[:, None] / quantum
    covariance = np.zeros((pulls.shape[1], pulls.shape[1]))
    for u_left in cells:  # a row of the lattice at a time: memory of angles × grid
        u = np.where(right[:, None], cells[None, :], u_left)
        pull = pulls.T @ ((np.floor(scaled - u + 0.5) + u - scaled) * (quantum / std))
        covariance += pull @ pull.T
    return covariance / grid**2
