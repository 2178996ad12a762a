"""Fit a robot's parameters to its log: multiple-shooting output error, CasADi + IPOPT.

The model is the generated plant (``twr_plant_<form>``, x, v, p → ẋ) and sensors
(``twr_sensors``): from the state at the start of each shooting interval the plant is
integrated sample by sample (RK4, the logged voltages held over each sample) and the
readings predicted at every sample (the accelerometer under the voltages of the sample
before, as the log's rows were read) are compared with the logged ones, each weighted
by its sensor's noise (the encoders' by their quantization). The unknowns are the free
physical parameters (in logarithms, so they stay positive), the gyro's and the
accelerometer's offsets, and the state at each interval start; continuity joins the
intervals. What a log determines are the lumped parameters' ratios to K_t n / R_m
(:mod:`twr_symbolic.model.identifiability`); the fit reports them with their intervals
too. (Fitting those ratios directly, without the physical structure, ran into local
minima where the coupling of pitch and yaw vanished.)

Why multiple shooting: an unstable plant (an inverted pendulum, even balanced) makes a
simulation over the whole log diverge for a wrong guess, and a prediction-error method
would need the estimator's model to be right first. Short intervals keep each
prediction near the data, and IPOPT handles the continuity constraints. IPOPT's Hessian
is Gauss-Newton's, JᵀJ of the weighted residuals, without the second derivatives of the
residuals and of the continuity constraints: a least-squares fit's own curvature near a
fit that explains the log, and 3–5 times cheaper per solve than the exact Hessian
through the plant's RK4 steps (same optimum: the estimates agree to 1.5e-8 on a 6 s
log, in 14 iterations instead of 35).

The confidence intervals come from the curvature at the optimum: with P the inverse of
the Gauss-Newton Hessian JᵀJ of the weighted residuals under the continuity constraints
(the KKT matrix, solved sparse), the estimates' covariance is P Jᵀ E[r rᵀ] J P, the
IMU's share from its residuals (white noise), the encoders' from their quantization
(not white: it holds while a wheel turns less than a count).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sparse
import scipy.sparse.linalg as sparse_linalg

from .. import layout, parameters
from ..errors import InputError
from ..runtime import artefacts
from ..runtime.log import Log
from ..runtime.loop import rk4

__all__ = ["OFFSETS", "ZERO_GUESS", "Fit", "fit", "reference_index"]

#: The starting value of a parameter whose guess is 0 (a friction left out) [SI].
ZERO_GUESS = 1e-3
#: The lattice of the encoders' quantization-grid shifts for the intervals, per wheel.
QUANTIZATION_GRID = 14
#: The sensor offsets the fit estimates besides the parameters.
OFFSETS = ("gyro_bias", "acc_x_offset", "acc_z_offset")
_N_X, _N_U = len(layout.STATE), len(layout.INPUTS)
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
        The fitted physical parameters, their estimates and standard deviations (SI).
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
        IPOPT's iterations, the wall time of the fit, IPOPT's return status.
    held
        Parameters a first fit found the log does not excite, held at the guess for
        this one (:func:`twr_symbolic.identification.identify.identify`).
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

    @property
    def ratio_indices(self) -> list[int]:
        """The k that the ratios are of (all but the reference)."""
        return [i for i in range(len(self.k)) if i != self.reference]

    def ratios(self) -> np.ndarray:
        """k_i / k_ref: the combinations the log determines."""
        return self.k[self.ratio_indices] / self.k[self.reference]

    def interval(self, level: float = 0.95) -> np.ndarray:
        """(n, 2) intervals of the estimates at ``level`` (normal in their logarithm, as
        they are fitted: always positive)."""
        spread = _z(level) * self.std / self.estimate
        with np.errstate(over="ignore"):
            return np.column_stack([self.estimate * np.exp(-spread),
                                    self.estimate * np.exp(spread)])  # fmt: skip

    def ratio_interval(self, level: float = 0.95) -> np.ndarray:
        """(n, 2) intervals of :meth:`ratios` at ``level`` (normal in their logarithm)."""
        spread = _z(level) * np.sqrt(np.clip(np.diag(self.ratio_covariance), 0, None))
        ratio = self.ratios()
        with np.errstate(over="ignore"):
            return np.column_stack([ratio * np.exp(-spread), ratio * np.exp(spread)])


def _z(level: float) -> float:
    from scipy.stats import norm

    return float(norm.ppf(0.5 + level / 2))


def _interval_function(plant: ca.Function, sensors: ca.Function, h: float, samples: int,
                       n_p: int) -> ca.Function:  # fmt: skip
    """(x0, p, mount, offsets, v_before, V (2×S)) → (x_end, Y (5×S)): one interval."""
    x0, p = ca.SX.sym("x0", _N_X), ca.SX.sym("p", n_p)
    mount, offsets = ca.SX.sym("mount", len(layout.MOUNT)), ca.SX.sym("offsets", len(OFFSETS))
    v_before, voltages = ca.SX.sym("v_before", _N_U), ca.SX.sym("V", _N_U, samples)
    error = ca.SX.zeros(_N_Y)
    for j, name in enumerate(("gyro_y", "acc_x", "acc_z")):
        error[_Y[name]] = offsets[j]
    x, previous, outputs = x0, v_before, []
    for i in range(samples):
        v = voltages[:, i]
        outputs.append(sensors(x, plant(x, previous, p), p, mount) + error)
        x = rk4(lambda state, v=v: plant(state, v, p), x, h)
        previous = v
    return ca.Function("twr_interval", [x0, p, mount, offsets, v_before, voltages],
                       [x, ca.horzcat(*outputs)])  # fmt: skip


def _gauss_newton(w: ca.MX, residual: ca.MX, n_g: int) -> ca.Function:
    """IPOPT's Hessian of the Lagrangian as Gauss-Newton's: σ JᵀJ (upper triangle) of the
    residuals r(w) of f = ½ |r|², the constraints' curvature left out."""
    jac, sigma = ca.jacobian(residual, w), ca.MX.sym("lam_f")
    inputs = [w, ca.MX.sym("p", 0), sigma, ca.MX.sym("lam_g", n_g)]
    return ca.Function("nlp_hess_l", inputs, [ca.triu(sigma * ca.mtimes(jac.T, jac))],
                       ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])  # fmt: skip


def _initial_states(log: Log, guess_p: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """A first guess of the state at each interval start, from the readings alone:
    ψ from the accelerometer, ψ̇ the gyro, θ and φ from the encoders, rates by
    differences."""
    y = log.readings()
    names = {name: i for i, name in enumerate(layout.PARAMETERS)}
    half_track = guess_p[names["W"]] / (2 * guess_p[names["R"]])
    psi = np.arctan2(-y[:, _Y["acc_x"]], y[:, _Y["acc_z"]])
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
    max_iterations: int = 200,
    start: Mapping[str, float] | None = None,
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
        Called with a line of text every few IPOPT iterations.
    start
        Where the free parameters start (name → value; default the guess's): a fit of
        part of the log, for instance. Their bounds stay the guess's.

    Raises
    ------
    InputError
        Unknown or repeated parameter names, a log shorter than two intervals.
    """
    names = tuple(free)
    order = list(artefacts.parameter_order(directory))
    unknown = [n for n in names if n not in order]
    if unknown or len(set(names)) != len(names) or not names:
        raise InputError(
            f"the parameters to fit must be distinct names of {', '.join(order)}; got "
            f"{', '.join(names) or 'none'}"
        )
    start_time = time.perf_counter()
    h = log.sample_period
    samples = max(1, round(interval / h))
    intervals = (log.n - 1) // samples
    if intervals < 2:
        raise InputError(f"the log is too short for two intervals of {interval:g} s")
    used = intervals * samples
    guess_p = artefacts.parameter_vector(guess, directory)
    index = [order.index(n) for n in names]
    initial = np.array([guess_p[i] if guess_p[i] > 0 else ZERO_GUESS for i in index])
    plausible = np.log(np.array([parameters.PLAUSIBLE[n] for n in names]) / initial[:, None])
    lower = np.maximum(plausible[:, 0], -math.log(1e3))
    upper = np.minimum(plausible[:, 1], math.log(1e3))

    plant = artefacts.load(layout.plant_function(form), "casadi", directory)
    sensors = artefacts.load(layout.SENSORS_FUNCTION, "casadi", directory)
    one = _interval_function(plant, sensors, h, samples, len(order))
    many = one.map(intervals, "thread", 2)

    std = log.sensors.measurement_std(h)  # the encoders' from their quantization
    silent = [name for name, value in zip(layout.MEASUREMENTS, std) if not value > 0]
    if silent:
        raise InputError(
            f"the log's sensors give {', '.join(silent)} no noise: the fit weights each "
            "reading by its noise; give the sensors' noise densities in the log's metadata"
        )
    y = log.readings()[:used].T  # (5, used)
    v = log.v[:used].T
    v_before = np.column_stack([np.zeros(_N_U), v[:, :-1]])[:, ::samples]
    mount = np.array(log.sensors.mount(guess))

    theta = ca.MX.sym("theta", len(names))  # log of p_i / initial_i
    offsets = ca.MX.sym("offsets", len(OFFSETS))
    states = ca.MX.sym("X", _N_X, intervals + 1)
    entries = [ca.MX(float(value)) for value in guess_p]
    for j, i in enumerate(index):
        entries[i] = initial[j] * ca.exp(theta[j])
    p = ca.vertcat(*entries)
    x_end, predicted = many(states[:, :-1], p, mount, offsets, ca.DM(v_before), ca.DM(v))
    residual = ca.vec((predicted - ca.DM(y)) * ca.DM(np.tile(1 / std[:, None], used)))
    continuity = ca.vec(x_end - states[:, 1:])
    w = ca.vertcat(theta, offsets, ca.vec(states))

    x_start = _initial_states(log, guess_p, np.arange(intervals + 1) * samples)
    gyro0 = float(np.median(y[0, : min(used, 200)]))
    theta0 = np.zeros(len(names))
    if start is not None:
        theta0 = np.log(np.array([start.get(n, s0) for n, s0 in zip(names, initial)]) / initial)
    w0 = np.concatenate([np.clip(theta0, lower, upper), [gyro0, 0.0, 0.0], x_start.ravel()])
    lbw, ubw = np.full(w.numel(), -np.inf), np.full(w.numel(), np.inf)
    lbw[: len(names)], ubw[: len(names)] = lower, upper

    nlp = {"x": w, "f": 0.5 * ca.sumsqr(residual), "g": continuity}
    options = {
        "ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": max_iterations,
        "ipopt.tol": 1e-8, "ipopt.sb": "yes", "show_eval_warnings": False,
    }  # fmt: skip
    if progress:
        options["iteration_callback"] = _Progress(w.numel(), continuity.numel(), progress)
    options["hess_lag"] = _gauss_newton(w, residual, continuity.numel())
    solver = ca.nlpsol("identify", "ipopt", nlp, options)
    solution = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=0, ubg=0)
    stats = solver.stats()
    w_opt = np.array(solution["x"]).ravel()

    # The curvature: Gauss-Newton Hessian under the continuity constraints.
    r_opt = np.array(ca.Function("r", [w], [residual])(w_opt)).ravel()
    jr = _sparse(ca.Function("jr", [w], [ca.jacobian(residual, w)])(w_opt))
    jg = _sparse(ca.Function("jg", [w], [ca.jacobian(continuity, w)])(w_opt))
    n_w, n_g = w.numel(), continuity.numel()
    sigma2 = float(r_opt @ r_opt / max(1, r_opt.size - (n_w - n_g)))
    # A direction the log does not excite has no curvature: a tiny ridge keeps the
    # solve regular and gives it a huge variance instead of a meaningless one.
    gauss_newton = jr.T @ jr
    ridge = 1e-10 * gauss_newton.diagonal().max()
    gauss_newton = gauss_newton + ridge * sparse.identity(n_w, format="csc")
    kkt = sparse.bmat([[gauss_newton, jg.T], [jg, None]], format="csc")
    n_theta = len(names) + len(OFFSETS)
    rhs = np.zeros((n_w + n_g, n_theta))
    rhs[np.arange(n_theta), np.arange(n_theta)] = 1.0
    inverse = sparse_linalg.splu(kkt).solve(rhs)[:n_w]  # (n_w, n_theta)
    # The estimates move with the residuals as P Jrᵀ r (P: the constrained inverse), so
    # their covariance is P Jrᵀ E[r rᵀ] Jr P. The IMU's noise is white: its share comes
    # from its residuals. An encoder's error is its quantization, a function of the
    # wheel's angle that stays put while the wheel turns less than a count, not white
    # noise: its share is that of the quantization of the fitted angles on grids
    # shifted by a fraction of a count, scaled up by the encoders' residuals where they
    # exceed the quantization (a model error). The ridge's share of P, σ² ridge P², is
    # what marks an unexcited direction.
    pulls = jr @ inverse  # (residuals, n_theta)
    encoder = np.zeros((used, _N_Y), dtype=bool)
    encoder[:, [_Y["enc_l"], _Y["enc_r"]]] = True
    encoder = encoder.ravel()  # the residuals run sample by sample, y's order within
    imu_scores = (pulls * np.where(encoder, 0.0, r_opt)[:, None]).reshape(used, _N_Y, n_theta)
    imu_scores = imu_scores.sum(axis=1)
    covariance = imu_scores.T @ imu_scores
    covariance += max(1.0, float(np.mean(r_opt[encoder] ** 2))) * _quantization_covariance(
        pulls[encoder],
        (r_opt * np.tile(std, used) + y.T.ravel())[encoder],
        log.sensors.encoder_quantum,
        std[_Y["enc_l"]],
    )
    covariance += sigma2 * ridge * inverse.T @ inverse
    std_all = np.sqrt(np.clip(np.diag(covariance), 0, None))
    estimate = initial * np.exp(w_opt[: len(names)])
    cov_theta = covariance[: len(names), : len(names)]
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = cov_theta / np.outer(std_all[: len(names)], std_all[: len(names)])
    values = dict(zip(order, guess_p.tolist()))
    values.update(zip(names, estimate.tolist()))
    # The determined combinations, k_i / k_ref, and their covariance (first order).
    k_name = layout.lumped_names(layout.plant_function(form))[0]
    k_of_p = artefacts.load(k_name, "casadi", directory)
    reference = reference_index(form, directory)
    log_ratio = ca.log(k_of_p(p))
    log_ratio = ca.vertcat(*[log_ratio[i] - log_ratio[reference]
                             for i in range(log_ratio.numel()) if i != reference])  # fmt: skip
    ratio_jacobian = np.array(ca.Function("jk", [theta], [ca.jacobian(log_ratio, theta)])(
        w_opt[: len(names)]))  # fmt: skip
    p_opt = np.array(ca.Function("p", [theta], [p])(w_opt[: len(names)])).ravel()
    per_signal = r_opt.reshape(-1, _N_Y).T  # residual is column-major: (5, used)
    k_opt = np.array(k_of_p(p_opt)).ravel()
    return Fit(
        form=form, names=names, estimate=estimate, std=estimate * std_all[: len(names)],
        values=values, guess=guess, k_names=tuple(f"k_{i + 1}" for i in range(len(k_opt))),
        reference=reference, k=k_opt,
        ratio_covariance=ratio_jacobian @ cov_theta @ ratio_jacobian.T,
        offsets=w_opt[len(names) : n_theta], offsets_std=std_all[len(names) : n_theta],
        residual_rms=np.sqrt(np.mean(per_signal**2, axis=1)), sigma2=sigma2,
        correlation=correlation, iterations=int(stats.get("iter_count", 0)),
        seconds=time.perf_counter() - start_time, status=str(stats.get("return_status", "")),
    )  # fmt: skip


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


def _sparse(matrix: ca.DM) -> sparse.csc_matrix:
    sp = matrix.sparsity()
    rows, cols = sp.get_triplet()
    return sparse.csc_matrix((np.array(matrix.nonzeros()), (rows, cols)), shape=matrix.shape)


class _Progress(ca.Callback):
    """IPOPT's iteration callback: reports the objective every few iterations."""

    def __init__(self, n_x: int, n_g: int, report: Callable[[str], None]):
        ca.Callback.__init__(self)
        self.n_x, self.n_g, self.report, self.iteration = n_x, n_g, report, 0
        self.construct("twr_identify_progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name in ("f",):
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.n_x)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.n_g)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        if self.iteration % 5 == 0:
            objective = float(arg[ca.nlpsol_out().index("f")])
            self.report(f"iteration {self.iteration:3d}: objective {objective:.6g}")
        self.iteration += 1
        return [0]
