"""The robot's sensors as symbolic models: an IMU on the body and the two motor encoders.

Frames and points are those of :mod:`twr_symbolic.model.multibody`: N inertial (N.z up),
A the heading frame (N turned by φ about N.z), B the body (A turned by ψ about A.y; B.x
forward, B.y the axle towards the left wheel, B.z up the body). The axle centre P moves
at R θ̇ along A.x (rolling). The IMU sits on the body at the mount point

    S = P + imu_forward B.x + imu_height B.z,

two sensor-setting symbols of this module (not robot parameters).

Readings, all in body axes (B.x, B.y, B.z), SI units
    gyro           the body's angular velocity ω_B/N = (−φ̇ sin ψ, ψ̇, φ̇ cos ψ) [rad/s];
    accelerometer  the specific force a_S − g⃗ = a_S + g N.z [m/s²]: at rest it reads
                   g N.z = (−g sin ψ, 0, g cos ψ), so upright (0, 0, g), and the tilt
                   is ψ = atan2(−acc_x, acc_z);
    encoders       each motor's shaft angle relative to the body, θ_l,r − ψ with
                   θ_l,r = θ ∓ (W / 2R) φ [rad] (the MuJoCo model's hinge angles).

The accelerometer needs θ̈, ψ̈, φ̈: :func:`sensor_model` gives it in the q̈ symbols, or,
given equations of motion, with q̈ = M⁻¹ f substituted, so that every reading is a
function of (x, v, p, mount).

The measurement vector of the estimators (:data:`MEASUREMENTS`)
    y = [gyro_y, acc_x, acc_z, enc_l, enc_r]   [rad/s, m/s², m/s², rad, rad].
    gyro_y is the pitch rate (plus the gyro's bias); acc_x and acc_z give the tilt
    through gravity; the two encoders give θ − ψ and the heading φ. The other three
    IMU axes are left out: gyro_x and acc_y vanish to first order at upright (they
    carry only products of rates and ψ) and gyro_z (φ̇ cos ψ) duplicates the
    encoders' yaw rate while needing a bias of its own.

:class:`SensorSettings` (from :mod:`twr_symbolic.sensor_settings`) holds the noise and bias
of each sensor, with the defaults of a common MEMS IMU (InvenSense MPU-6050) and the LEGO
NXT motor's encoder, and the mount.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import sympy as sp

from .. import layout
from ..sensor_settings import STANDARD_GRAVITY, SensorSettings
from .mechanics import EquationsOfMotion, q, q_ddot, q_dot
from .symbols import (
    SYMBOLS,
    phi,
    psi,
    theta,
)

__all__ = [
    "ACCELEROMETER",
    "ENCODERS",
    "GYRO",
    "MEASUREMENTS",
    "MEASUREMENT_SYMBOLS",
    "MOUNT",
    "STANDARD_GRAVITY",
    "SensorModel",
    "SensorSettings",
    "encoder_inverse",
    "gyro_bias",
    "imu_forward",
    "imu_height",
    "measurement",
    "mount_substitutions",
    "sensor_model",
    "tilt_from_accelerometer",
    "with_accelerations",
]

#: The IMU's mount on the body [m]: height along B.z above the axle, forward along B.x.
imu_height = sp.Symbol("imu_height", nonnegative=True)
imu_forward = sp.Symbol("imu_forward", real=True)
MOUNT: tuple[sp.Symbol, sp.Symbol] = (imu_height, imu_forward)
#: The gyro's bias on its pitch axis [rad/s]: gyro_y reads ψ̇ + gyro_bias.
gyro_bias = sp.Symbol("gyro_bias", real=True)

#: The names of the three readings of each IMU sensor and of the two encoders.
GYRO: tuple[str, ...] = ("gyro_x", "gyro_y", "gyro_z")
ACCELEROMETER: tuple[str, ...] = ("acc_x", "acc_y", "acc_z")
ENCODERS: tuple[str, ...] = ("enc_l", "enc_r")
#: y, the measurements the estimators use, in this order (see the module's docstring).
MEASUREMENTS: tuple[str, ...] = layout.MEASUREMENTS
MEASUREMENT_SYMBOLS = sp.ImmutableMatrix([sp.Symbol(name, real=True) for name in MEASUREMENTS])

g, R, W = SYMBOLS["g"], SYMBOLS["R"], SYMBOLS["W"]


@dataclass(frozen=True)
class SensorModel:
    """The sensors' readings as SymPy expressions.

    Attributes
    ----------
    gyro
        3×1, the body's angular velocity in body axes [rad/s], in (ψ, ψ̇, φ̇); no bias.
    accelerometer
        3×1, the specific force at the mount in body axes [m/s²], in (x, q̈, g, R, mount)
        or, with accelerations substituted, in (x, v, p, mount).
    encoders
        2×1, the wheels' angles relative to the body, θ ∓ (W / 2R) φ − ψ [rad].
    """

    gyro: sp.ImmutableMatrix
    accelerometer: sp.ImmutableMatrix
    encoders: sp.ImmutableMatrix

    def measurement(self) -> sp.ImmutableMatrix:
        """y of :data:`MEASUREMENTS`: [ψ̇-axis gyro + gyro_bias, acc_x, acc_z, enc_l, enc_r]."""
        return sp.ImmutableMatrix(
            [
                self.gyro[1] + gyro_bias,
                self.accelerometer[0],
                self.accelerometer[2],
                self.encoders[0],
                self.encoders[1],
            ]
        )


def _tidy(expr: sp.Expr) -> sp.Expr:
    """Expanded, with sin²ψ + cos²ψ = 1 applied where a dot product leaves it."""
    expr = sp.expand(expr)
    shorter = sp.expand(expr.xreplace({sp.cos(psi) ** 2: 1 - sp.sin(psi) ** 2}))
    return shorter if sp.count_ops(shorter) < sp.count_ops(expr) else expr


@functools.cache
def _kinematic_model() -> SensorModel:
    """The readings by point kinematics (v2pt / a2pt theory), in the q̈ symbols."""
    from sympy.physics.mechanics import Point, ReferenceFrame, dynamicsymbols

    TH, PS, PH = dynamicsymbols("TH PS PH")
    t = dynamicsymbols._t
    N = ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (PH, N.z))
    B = A.orientnew("B", "Axis", (PS, A.y))

    origin = Point("O")
    origin.set_vel(N, 0)
    axle = origin.locatenew("P", 0)  # its position never enters: only its motion does
    axle.set_vel(N, R * TH.diff(t) * A.x)  # rolling; acc(N) is its derivative in N
    mount = axle.locatenew("S", imu_forward * B.x + imu_height * B.z)
    mount.v2pt_theory(axle, N, B)
    mount.a2pt_theory(axle, N, B)

    omega = B.ang_vel_in(N)
    specific_force = mount.acc(N) + g * N.z
    # Second derivatives first: they contain the first ones.
    plain = [
        {c.diff(t, 2): a for c, a in zip((TH, PS, PH), q_ddot)},
        {c.diff(t): v for c, v in zip((TH, PS, PH), q_dot)},
        dict(zip((TH, PS, PH), q)),
    ]

    def body_axes(vector) -> sp.ImmutableMatrix:
        entries = []
        for axis in (B.x, B.y, B.z):
            e = vector.dot(axis)
            for step in plain:
                e = e.xreplace(step)
            entries.append(_tidy(e))
        return sp.ImmutableMatrix(entries)

    encoders = sp.ImmutableMatrix(
        [theta - W / (2 * R) * phi - psi, theta + W / (2 * R) * phi - psi]
    )
    return SensorModel(body_axes(omega), body_axes(specific_force), encoders)


def with_accelerations(expr, eom: EquationsOfMotion):
    """``expr`` with θ̈, ψ̈, φ̈ replaced by q̈ = M⁻¹ f of ``eom`` (then in x, v, p)."""
    accelerations = eom.accelerations
    return sp.sympify(expr).xreplace(dict(zip(q_ddot, accelerations)))


@functools.cache
def sensor_model(eom: EquationsOfMotion | None = None) -> SensorModel:
    """The gyro, accelerometer and encoder readings.

    Parameters
    ----------
    eom
        ``None``: the accelerometer in the symbols θ̈, ψ̈, φ̈. Equations of motion
        (``mechanics.derive(form)``): with their accelerations substituted, so every
        reading is a function of the state x, the voltages v, the parameters p and the
        mount (:data:`MOUNT`).

    Returns
    -------
    SensorModel
        Immutable and cached per ``eom``.
    """
    model = _kinematic_model()
    if eom is None:
        return model
    return SensorModel(
        model.gyro, sp.ImmutableMatrix(with_accelerations(model.accelerometer, eom)), model.encoders
    )


def measurement(eom: EquationsOfMotion | None = None) -> sp.ImmutableMatrix:
    """y = h(x, v, p, mount, gyro_bias), 5×1 in the order of :data:`MEASUREMENTS`.

    With ``eom`` ``None`` the accelerometer rows are in θ̈, ψ̈, φ̈ (see :func:`sensor_model`).
    """
    return sensor_model(eom).measurement()


def tilt_from_accelerometer(acc_x, acc_z):
    """ψ from the specific force at rest, atan2(−acc_x, acc_z) [rad].

    Exact when the mount does not accelerate (at rest the accelerometer reads
    (−g sin ψ, 0, g cos ψ)); under motion it is off by the mount's acceleration / g.
    """
    return sp.atan2(-acc_x, acc_z)


def encoder_inverse(enc_l, enc_r, psi_estimate):
    """(θ, φ) from the encoder readings and a pitch: θ = mean + ψ, φ = R (r − l) / W."""
    return (enc_l + enc_r) / 2 + psi_estimate, R * (enc_r - enc_l) / W


def mount_substitutions(settings: SensorSettings, params) -> dict[sp.Symbol, float]:
    """``{imu_height: value, imu_forward: value}`` of ``settings`` on the robot ``params``
    (checked by :meth:`SensorSettings.mount`)."""
    return dict(zip(MOUNT, settings.mount(params)))
