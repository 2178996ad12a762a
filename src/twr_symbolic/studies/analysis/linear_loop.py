"""The sampled closed loop, linearized at the upright equilibrium and opened at the plant input.

The loop is the runtime's sample (:mod:`twr_symbolic.runtime.sample`): read, delay,
estimate, act, hold. Linearized at rest (x = 0, v = 0, the references 0, the estimator
at its fixed point on the reading at rest) it is, per sample k,

    ξ_{k+1} = A ξ_k + B d_k,    v_k = C ξ_k,

where d_k are the voltages the motors get over sample k and v_k what the controller
commands; the loop is closed by d = v. ξ holds the plant's state, the voltage held
over the sample before (the accelerometer reads the acceleration it makes), the
estimator's state, the line of delayed readings and the command of the sample before
(the estimator is given the commanded voltage, as on a robot). The plant moves on by
the exact zero-order hold of the generated plant's Jacobians (the sampled LQR's
``zoh_discretize``); the sensors are the generated ``twr_sensors`` without their errors
(the encoders' quantization and the IMU's noise and bias are not linear); the motor
driver is ideal (its PWM steps and deadband are not linear either). The controllers'
linearization is backstepping's equivalent linear law u = −K x (LQR's is its own K).

States the loop never changes (the complementary filter's gyro bias, held from its
start) are left out of the closed loop's eigenvalues: an eigenvalue 1 of a constant
is no instability.
"""

from __future__ import annotations

import dataclasses
import functools

import casadi as ca
import numpy as np

from ... import layout
from ...design.lqr import zoh_discretize
from ...errors import SettingsError
from ...runtime import artefacts, sample
from ...runtime.inputs import controller_gains, estimation, sensor_mount
from ...runtime.settings import LoopSettings, Sensors

__all__ = ["BREAKS", "LinearLoop", "linear_loop"]

_N_STATE, _N_U, _N_Y = len(layout.STATE), len(layout.INPUTS), len(layout.MEASUREMENTS)
_N_YD, _N_PHID = len(layout.PITCH_REFERENCE), len(layout.YAW_REFERENCE)
_N_PITCH = len(layout.PITCH_STATE)
_MIXING = np.array(layout.MIXING)
#: Where a loop is broken, and the channel each one is: (name, the row c of the
#: coordinates w = T v it is in, T). Each motor's voltage; the pitch law's
#: u1 = v_l + v_r and the yaw law's u2 = v_r − v_l.
BREAKS: dict[str, tuple[int, np.ndarray]] = {
    "left": (0, np.eye(_N_U)),
    "right": (1, np.eye(_N_U)),
    "pitch": (0, np.linalg.inv(_MIXING)),
    "yaw": (1, np.linalg.inv(_MIXING)),
}
#: The chunk of samples the estimator's fixed point is sought in, and the most chunks.
_CHUNK, _MAX_CHUNKS = 1000, 600


@dataclasses.dataclass(frozen=True)
class LinearLoop:
    """ξ⁺ = A ξ + B d, v = C ξ: the sampled loop at rest, open at the plant input.

    Attributes
    ----------
    A, B, C
        The matrices (n×n, n×2, 2×n); d and v in ``layout.INPUTS`` order [V].
    sample_period
        h [s].
    controller, estimator, delay, plant
        What the loop is: the laws, what they read, the samples between measuring and
        acting, and the generated plant form linearized.
    gains
        (K_pitch (4), K_yaw (2)): the laws' linearization, u1 = −K_pitch x_pitch and
        u2 = −K_yaw x_yaw on the state the controller reads.
    moving
        The indices of ξ the loop changes (the others are constants).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    sample_period: float
    controller: str
    estimator: str
    delay: int
    plant: str
    gains: tuple[np.ndarray, np.ndarray]
    moving: np.ndarray

    def closed(self) -> np.ndarray:
        """A + B C: the closed loop, on the states that move."""
        a = self.A + self.B @ self.C
        return a[np.ix_(self.moving, self.moving)]

    def spectral_radius(self) -> float:
        """The largest |eigenvalue| of the closed loop: below 1 when it is stable."""
        return float(np.max(np.abs(np.linalg.eigvals(self.closed()))))

    def broken_at(self, at: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_L, B_L, C_L) of the SISO loop transfer function L(z) = C_L (zI − A_L)⁻¹ B_L
        broken at ``at`` (:data:`BREAKS`), the other channel closed; the feedback is
        negative: the loop is stable as 1 + L."""
        row, T = BREAKS[at]
        other = 1 - row
        inverse = np.linalg.inv(T)
        # The plant gets v = T⁻¹ w with w_row = d (the input), w_other = (T v_cmd)_other.
        a = self.A + self.B @ inverse[:, [other]] @ (T[[other]] @ self.C)
        return a, self.B @ inverse[:, [row]], -(T[[row]] @ self.C)


def _jacobians(f: ca.Function, at: list) -> list[np.ndarray]:
    """∂ output / ∂ input for every input of ``f`` (one output), at ``at``."""
    symbols = [ca.MX.sym(f"a{i}", f.size_in(i)) for i in range(f.n_in())]
    out = f(*symbols)
    jac = ca.Function("jacobians", symbols, [ca.jacobian(out, s) for s in symbols])
    return [np.array(j) for j in jac(*at)]


@functools.cache
def _plant(plant: str, directory) -> tuple[np.ndarray, np.ndarray]:
    """(A_c, B_c) of the generated plant at rest, on the folder's robot."""
    p = artefacts.parameter_vector(artefacts.robot(directory), directory)
    f = sample.plant(plant, "casadi", directory)
    x, v = ca.MX.sym("x", _N_STATE), ca.MX.sym("v", _N_U)
    rates = ca.Function("rates", [x, v], [f(x, v, p)])
    return tuple(_jacobians(rates, [np.zeros(_N_STATE), np.zeros(_N_U)]))


def linear_loop(
    controller: str, estimator: str = "none", delay: int = 0, plant: str = "exact",
    directory=None,
) -> LinearLoop:  # fmt: skip
    """The loop of ``controller`` reading ``estimator`` (``"none"``: the true state) with
    ``delay`` samples between measuring and acting, on the generated ``plant`` form of
    the folder's robot, at its sample period (:class:`LinearLoop`).

    Raises
    ------
    SettingsError
        An unknown controller, estimator or plant form, or a delay outside
        [0, ``layout.MAX_DELAY``).
    """
    if plant not in layout.PLANTS:
        forms = ", ".join(layout.PLANTS)
        raise SettingsError(f"the analysis linearizes a generated plant ({forms}), not {plant!r}")
    settings = LoopSettings(
        plant=plant, controller=controller, estimator=estimator,
        sample_period=artefacts.hardware(directory).sample_period,
        v_max=artefacts.hardware(directory).v_max, sensors=Sensors(delay=delay),
    )  # fmt: skip
    h = settings.sample_period
    phi, gamma = zoh_discretize(*_plant(plant, directory), h)
    gains = controller_gains(controller, directory)
    build = _true_state if estimator == "none" else _estimated
    step, xi0 = build(settings, phi, gamma, gains, directory)
    xi, d = ca.MX.sym("xi", len(xi0)), ca.MX.sym("d", _N_U)
    following, v = step(xi, d)
    jac = ca.Function("loop", [xi, d], [ca.jacobian(following, xi), ca.jacobian(following, d),
                                       ca.jacobian(v, xi)])  # fmt: skip
    A, B, C = (np.array(m) for m in jac(xi0, np.zeros(_N_U)))
    return LinearLoop(
        A, B, C, h, controller, estimator, delay, plant,
        _equivalent_gains(controller, settings.v_max, gains, directory), _moving(A, B),
    )  # fmt: skip


def _true_state(settings: LoopSettings, phi, gamma, gains, directory):
    """ξ = [x, the line of measured states]: the controller reads the exact state."""
    delay = settings.sensors.delay
    control = sample.true_state_sample(
        settings.controller, settings.v_max, None, delay, "casadi", directory
    )
    p = artefacts.parameter_vector(artefacts.robot(directory), directory)

    def step(xi, d):
        x = xi[:_N_STATE]
        v, line = control(x, 0, xi[_N_STATE:], np.zeros(_N_YD), np.zeros(_N_PHID), p, *gains)
        return ca.vertcat(ca.mtimes(ca.DM(phi), x) + ca.mtimes(ca.DM(gamma), d), line), v

    return step, np.zeros(_N_STATE * (1 + delay))


def _estimated(settings: LoopSettings, phi, gamma, gains, directory):
    """ξ = [x, d of the sample before, z, the line of (reading, command) pairs, the
    command of the sample before]."""
    delay, estimator = settings.sensors.delay, settings.estimator
    control = sample.estimated_sample(
        settings.controller, estimator, settings.v_max, delay, "casadi", directory
    )
    chosen = estimation(settings, directory)
    p = artefacts.parameter_vector(artefacts.robot(directory), directory)
    mount = sensor_mount(settings.sensors, directory)
    sensors = artefacts.load(layout.SENSORS_FUNCTION, "casadi", directory)
    f = sample.plant(settings.plant, "casadi", directory)
    rest = np.array(sensors(np.zeros(_N_STATE), np.zeros(_N_STATE), p, mount)).ravel()
    pair = np.concatenate([rest, np.zeros(_N_U)])
    references = (np.zeros(_N_YD), np.zeros(_N_PHID))
    start = sample.estimator_start(estimator, settings.sensors.estimated_counts(), "casadi",
                                   directory)  # fmt: skip
    z0 = np.array(start(np.zeros(_N_STATE), np.zeros(len(layout.NOISE)), p, chosen.p,
                        chosen.constants, mount, 0.0, np.zeros(2))).ravel()  # fmt: skip
    z0 = _fixed_point(control, z0, np.tile(pair, delay), rest, references, chosen, gains)
    n_z, width = len(z0), (_N_Y + _N_U) * delay

    def step(xi, d):
        x, held = xi[:_N_STATE], xi[_N_STATE : _N_STATE + _N_U]
        at = _N_STATE + _N_U
        z, line, before = xi[at : at + n_z], xi[at + n_z : at + n_z + width], xi[-_N_U:]
        y = sensors(x, f(x, held, p), p, mount)
        z_next, line_next, v, _ = control(z, line, y, before, *references, chosen.p,
                                          chosen.constants, *gains)  # fmt: skip
        x_next = ca.mtimes(ca.DM(phi), x) + ca.mtimes(ca.DM(gamma), d)
        return ca.vertcat(x_next, d, z_next, line_next, v), v

    xi0 = np.concatenate([np.zeros(_N_STATE + _N_U), z0, np.tile(pair, delay), np.zeros(_N_U)])
    return step, xi0


def _fixed_point(control, z0, line, rest, references, chosen, gains) -> np.ndarray:
    """The estimator's state at rest: stepped on the reading at rest until it stops
    changing (an extended Kalman filter's covariance converging)."""
    z = ca.MX.sym("z", len(z0))
    z_next = control(z, line, rest, np.zeros(_N_U), *references, chosen.p, chosen.constants,
                     *gains)[0]  # fmt: skip
    one = ca.Function("at_rest", [z], [z_next])
    chunk = one.mapaccum(_CHUNK)
    for _ in range(_MAX_CHUNKS):
        z1 = np.array(chunk(z0))[:, -1]
        if np.max(np.abs(z1 - z0)) <= 1e-12 * (1.0 + np.max(np.abs(z1))):
            return z1
        z0 = z1
    return z0  # still creeping (a covariance of a slow drift): the gains have settled


def _equivalent_gains(controller, v_max, gains, directory) -> tuple[np.ndarray, np.ndarray]:
    """(K_pitch, K_yaw) with u = −K x: the laws linearized at rest."""
    control = sample.controller(controller, v_max, "casadi", directory)
    x = ca.MX.sym("x", _N_STATE)
    v = control(x, np.zeros(_N_YD), np.zeros(_N_PHID), *gains)
    u = ca.mtimes(ca.DM(np.linalg.inv(_MIXING)), v)
    k = -np.array(ca.Function("k", [x], [ca.jacobian(u, x)])(np.zeros(_N_STATE)))
    return k[0, :_N_PITCH], k[1, _N_PITCH:]


def _moving(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """The indices of the states that are not constants (ξ_i⁺ = ξ_i whatever else)."""
    eye = np.eye(len(A))
    frozen = [
        i for i in range(len(A)) if np.array_equal(A[i], eye[i]) and not np.any(B[i])
    ]  # fmt: skip
    return np.setdiff1d(np.arange(len(A)), frozen)
