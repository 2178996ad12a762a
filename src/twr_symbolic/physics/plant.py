"""The robot in MuJoCo, stepped at the controller's sample period, in our coordinates.

>>> plant = MujocoPlant(parameters.load("paper"))            # doctest: +SKIP
>>> plant.set_state([0, 0.1, 0, 0, 0, 0])
>>> x = plant.step([1.0, 1.0])        # one sample: the voltages held for the sample period
>>> plant.contact_log().clean()       # per sample: were both tyres rolling?

Mapping between MuJoCo's state and x = [θ, ψ, θ̇, ψ̇, φ, φ̇] (see :mod:`.mjcf`):

* ``qpos = [X, Y, Z, q_w, q_x, q_y, q_z, h_l, h_r]``: the chassis frame (origin at the
  axle centre) in the world, its orientation a scalar-first quaternion; h_j = θ_j − ψ
  the hinge angles. ``qvel`` has the origin's velocity in the world frame, the
  angular velocity in the chassis' own frame, and the hinge rates; ``qacc`` likewise.
* The chassis' orientation is Rz(φ) Rx(ρ) Ry(ψ): heading φ, roll ρ of the axle (zero
  while both wheels are on a flat floor), pitch ψ about the axle. Its angular
  velocity is φ̇ e_z + ρ̇ h + ψ̇ a (h the horizontal heading, a the axle).
* θ = ψ + (h_l + h_r)/2 and θ̇ = ψ̇ + (ḣ_l + ḣ_r)/2; ψ and φ are continued across
  samples (a body below the axle, many turns).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .. import layout
from ..errors import InputError, SettingsError, number_setting
from .mjcf import Options, as_parameters, mjcf, options

__all__ = ["ContactLog", "MujocoMissingError", "MujocoPlant", "import_mujoco"]

#: A contact point moving faster than this [m/s] is sliding (the soft contact's creep
#: while rolling stays below ~1e-4 m/s; R·Δθ̇ = 1e-3 m/s is Δθ̇ = 2.5e-2 rad/s).
SLIP_TOLERANCE = 1e-3
#: Friction use |f_t| / (μ f_n) at which a tyre is sliding (on the Coulomb cone).
USE_TOLERANCE = 0.99
#: A tyre pressed into the floor less than this fraction of its depth at rest is leaving
#: it: RK4's intermediate stages then find it out of contact, and the lost support kicks
#: the wheel (MuJoCo's soft contact holds the full load down to a nanometre).
LIFT_DEPTH = 0.05
_CHUNK = 1024  # samples of raw contact data reduced at a time
_FIELDS = 8  # per contact slot: found, force (normal, t1, t2), dist, linvel (normal, t1, t2)


class MujocoMissingError(InputError):
    """MuJoCo is not installed (it is an optional dependency)."""


def import_mujoco():
    """The ``mujoco`` module, or a :class:`MujocoMissingError` saying how to install it."""
    try:
        import mujoco
    except ImportError as exc:
        raise MujocoMissingError(
            f"the MuJoCo plant needs the mujoco package: pip install 'twr-symbolic[mujoco]' ({exc})"
        ) from None
    return mujoco


@dataclass(frozen=True)
class ContactLog:
    """What the tyres did, per sample and wheel (columns [left, right]).

    Each array has a row per sample; the values are the worst over the MuJoCo steps of
    the sample, taken at the start of each step.

    normal
        The least normal force [N] (summed over a tyre's contacts).
    slip
        The largest speed of a contact point over the floor [m/s] (the soft contact's
        creep while rolling, the sliding speed when sliding).
    use
        The largest friction use |f_t| / (μ f_n): 1 is the Coulomb cone (sliding).
    lost
        Whether a tyre had no contact, or no normal force, at some step (lift-off).
    depth
        The least penetration of a tyre into the floor [m].
    penetration
        The penetration at rest [m]: a tyre much less deep is about to leave the floor.
    friction, sample_period
        μ of the model and the sample period [s] (for times in :meth:`summary`).
    """

    normal: np.ndarray
    slip: np.ndarray
    use: np.ndarray
    lost: np.ndarray
    depth: np.ndarray
    penetration: float
    friction: float
    sample_period: float

    def __len__(self) -> int:
        return len(self.normal)

    def sliding(self, slip_tolerance: float = SLIP_TOLERANCE) -> np.ndarray:
        """(n,) whether a tyre slid in each sample (on the cone, or moving > tolerance)."""
        return np.any((self.use >= USE_TOLERANCE) | (self.slip > slip_tolerance), axis=1)

    def lifted(self) -> np.ndarray:
        """(n,) whether a tyre left the floor in each sample, or was about to: lost, or
        pressed in less than ``LIFT_DEPTH`` of its depth at rest."""
        shallow = ~(self.depth >= LIFT_DEPTH * self.penetration)
        return np.any(self.lost | ~(self.normal > 0) | shallow, axis=1)

    def clean(self, slip_tolerance: float = SLIP_TOLERANCE) -> np.ndarray:
        """(n,) whether both tyres rolled in each sample: in contact and not sliding."""
        return ~(self.sliding(slip_tolerance) | self.lifted())

    def rolling(self, slip_tolerance: float = SLIP_TOLERANCE) -> int:
        """The number of samples before the first that was not clean (all: len)."""
        bad = np.flatnonzero(~self.clean(slip_tolerance))
        return int(bad[0]) if len(bad) else len(self)

    def cut(self, n: int) -> ContactLog:
        """The first ``n`` samples."""
        return replace(
            self,
            normal=self.normal[:n],
            slip=self.slip[:n],
            use=self.use[:n],
            lost=self.lost[:n],
            depth=self.depth[:n],
        )

    def summary(self) -> dict:
        """The run in numbers (JSON-ready): worst values, counts and first times [s]."""
        h = self.sample_period

        def first(flags):
            return float(np.argmax(flags) * h) if flags.any() else None

        sliding, lifted = self.sliding(), self.lifted()
        some = len(self) > 0
        return {
            "samples": len(self),
            "min_normal_force": float(self.normal.min()) if some else None,
            "max_slip": float(self.slip.max()) if some else None,
            "max_friction_use": float(self.use.max()) if some else None,
            "friction_needed": float(self.use.max() * self.friction) if some else None,
            "sliding_samples": int(sliding.sum()),
            "first_sliding": first(sliding),
            "lift_off_samples": int(lifted.sum()),
            "first_lift_off": first(lifted),
            "rolling_until": self.rolling() * h,
        }


def _wrap_near(angle: float, previous: float) -> float:
    """``angle`` plus the multiple of 2π that brings it nearest ``previous``."""
    return previous + (angle - previous + math.pi) % (2 * math.pi) - math.pi


def _rotation(psi: float, phi: float, roll: float) -> np.ndarray:
    """Rz(φ) Rx(ρ) Ry(ψ)."""
    cp, sp = math.cos(psi), math.sin(psi)
    cf, sf = math.cos(phi), math.sin(phi)
    cr, sr = math.cos(roll), math.sin(roll)
    rz = np.array([[cf, -sf, 0.0], [sf, cf, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return rz @ rx @ ry


class MujocoPlant:
    """The robot in MuJoCo: set a state, hold voltages for a sample, read the state.

    Parameters
    ----------
    params
        The robot (:class:`twr_symbolic.parameters.Parameters`).
    sample_period
        The controller's sample period [s] (zero-order hold of the voltages): a
        multiple of the timestep, each sample that many MuJoCo steps.
    **options
        The model's options, :func:`twr_symbolic.physics.mjcf.mjcf`'s keywords
        (``slope``, ``step_height``, ``step_at``, ``friction``, ``timestep``,
        ``v_max``, ``body_contact``, ``imu_height``, ``imu_forward``).

    Attributes
    ----------
    model, data
        MuJoCo's ``MjModel`` and ``MjData`` (the plant's own: read them, do not step them).
    xml
        The MJCF text.
    penetration
        How deep each tyre sinks into the floor at rest [m] (the soft contact's spring).
    """

    def __init__(self, params, *, sample_period: float = layout.DEFAULT_SAMPLE_PERIOD, **options_):
        mujoco = import_mujoco()
        self._mj = mujoco
        self.params = as_parameters(params)
        self.options: Options = options(**options_)
        self.xml = mjcf(self.params, **options_)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)  # for accelerations and placing
        h = number_setting("sample_period", sample_period, 0.0, 1.0, unit="s", low_open=True)
        steps = round(h / self.options.timestep)
        if steps < 1 or abs(steps * self.options.timestep - h) > 1e-9 * h:
            raise SettingsError(
                f"sample_period {h:g} s must be a multiple of the timestep "
                f"{self.options.timestep:g} s"
            )
        self.sample_period, self.substeps = h, steps
        m, name = self.model, mujoco.mj_name2id
        joint = [name(m, mujoco.mjtObj.mjOBJ_JOINT, f"hinge_{s}") for s in "lr"]
        self._hinge_q = [int(m.jnt_qposadr[j]) for j in joint]
        self._hinge_v = [int(m.jnt_dofadr[j]) for j in joint]
        self._wheels = [name(m, mujoco.mjtObj.mjOBJ_BODY, f"wheel_{s}") for s in "lr"]
        sensor = name(m, mujoco.mjtObj.mjOBJ_SENSOR, "contact_l")
        self._slots = int(m.sensor_dim[sensor]) // _FIELDS
        self._width = 2 * self._slots * _FIELDS  # both tyres' contact sensors, first
        self._sensor_at = [
            int(m.sensor_adr[name(m, mujoco.mjtObj.mjOBJ_SENSOR, sensor)])
            for sensor in ("gyro", "accelerometer", "encoder_l", "encoder_r")
        ]
        self._warnings = [
            mujoco.mjtWarning.mjWARN_BADQACC,
            mujoco.mjtWarning.mjWARN_BADQVEL,
            mujoco.mjtWarning.mjWARN_BADQPOS,
        ]
        self.penetration = 0.0
        self.penetration = self._static_penetration()
        self.set_state(np.zeros(len(layout.STATE)))

    # --- placing the robot ------------------------------------------------------------

    def _static_penetration(self) -> float:
        """The tyres' depth in the floor at rest, upright: the axle's normal acceleration 0."""
        n = np.array(self.options.normal)
        low, high = 0.0, 1e-3
        for _ in range(50):  # bisection: the deeper, the harder the floor pushes back
            middle = (low + high) / 2
            self._place(self._scratch, np.zeros(6), (0.0, 0.0), middle, project=False)
            self._mj.mj_forward(self.model, self._scratch)
            low, high = (middle, high) if n @ self._scratch.qacc[:3] < 0 else (low, middle)
        return (low + high) / 2

    def _check_start(self, centres: np.ndarray) -> None:
        o = self.options
        if o.step_height > 0 and np.max(centres[:, 0]) + self.params.R >= o.step_at:
            raise SettingsError(
                f"the robot must start clear of the step at x = {o.step_at:g} m: its tyres "
                f"reach x = {np.max(centres[:, 0]) + self.params.R:.4g} m"
            )
        if o.step_height < 0 and np.max(centres[:, 0]) >= o.step_at:
            raise SettingsError(f"the robot must start before the step down at x = {o.step_at:g} m")

    def _place(self, data, x, position, penetration: float, *, project: bool = True) -> None:
        """Write state x at the planar position into ``data``: both tyres on the floor."""
        mj, m, p, o = self._mj, self.model, self.params, self.options
        theta, psi, theta_dot, psi_dot, phi, phi_dot = (float(v) for v in x)
        mj.mj_resetData(m, data)
        s = o.slope
        # The axle parallel to the tilted floor: roll tan ρ = −sin φ tan s.
        roll = math.atan(-math.sin(phi) * math.tan(s))
        roll_dot = -math.cos(phi) * math.tan(s) * phi_dot / (1 + (math.sin(phi) * math.tan(s)) ** 2)
        rotation = _rotation(psi, phi, roll)
        axle = rotation[:, 1]
        heading = np.array([math.cos(phi), math.sin(phi), 0.0])
        normal = np.array(o.normal)
        clearance = p.R - penetration  # centres above the floor along its normal
        px, py = (float(c) for c in position)
        centre = np.array([px, py, (clearance + math.sin(s) * px) / math.cos(s)])
        wheels = np.array([centre + p.W / 2 * axle, centre - p.W / 2 * axle])
        self._check_start(wheels)
        forward = np.cross(axle, normal)
        forward /= np.linalg.norm(forward)
        half_track = p.W / (2 * p.R)
        data.qpos[:3] = centre
        mj.mju_mat2Quat(data.qpos[3:7], rotation.ravel())
        data.qpos[self._hinge_q] = [theta - half_track * phi - psi, theta + half_track * phi - psi]
        data.qvel[:3] = p.R * theta_dot * forward
        omega = phi_dot * np.array([0.0, 0.0, 1.0]) + roll_dot * heading + psi_dot * axle
        data.qvel[3:6] = rotation.T @ omega
        data.qvel[self._hinge_v] = [
            theta_dot - half_track * phi_dot - psi_dot,
            theta_dot + half_track * phi_dot - psi_dot,
        ]
        mj.mj_forward(m, data)
        if project:
            self._roll_without_slip(data, wheels - clearance * normal)

    def _roll_without_slip(self, data, contacts: np.ndarray) -> None:
        """Make the tyres' material points at the floor still: the nearest velocity in
        the kinetic-energy metric (an inelastic landing) with the contacts at rest."""
        mj, m = self._mj, self.model
        rows = []
        for body, point in zip(self._wheels, contacts):
            jacp = np.zeros((3, m.nv))
            mj.mj_jac(m, data, jacp, None, point, body)
            rows.append(jacp)
        J = np.vstack(rows)
        mass = np.zeros((m.nv, m.nv))
        mj.mj_fullM(m, data, mass)
        inverse_mass_Jt = np.linalg.solve(mass, J.T)
        impulse = np.linalg.pinv(J @ inverse_mass_Jt, rcond=1e-10) @ (J @ data.qvel)
        data.qvel[:] = data.qvel - inverse_mass_Jt @ impulse
        mj.mj_forward(m, data)

    def set_state(self, x, position=(0.0, 0.0)) -> None:
        """Put the robot at state x = [θ, ψ, θ̇, ψ̇, φ, φ̇], its axle centre at (X, Y) [m].

        Both tyres rest on the floor at the static penetration, the axle parallel to the
        floor (rolled on a slope when φ ≠ 0); the velocities are the rolling ones, made
        exactly consistent with the contacts (the nearest in kinetic energy). The
        contact log starts again.
        """
        x = _vector("x", x, len(layout.STATE))
        position = _vector("position", position, 2)
        self._place(self.data, x, position, self.penetration)
        self._psi, self._phi = float(x[1]), float(x[4])
        self._raw = np.empty((_CHUNK * self.substeps, self._width))
        self._row = 0
        self._reduced: list[np.ndarray] = []
        self._bad = sum(self.data.warning[w].number for w in self._warnings)
        self.diverged = False

    # --- stepping ---------------------------------------------------------------------

    def step(self, v) -> np.ndarray:
        """Hold v = [v_l, v_r] [V], clipped to ±v_max, for one sample; the new state.

        After a numerical blow-up (MuJoCo resets its state and warns) the state is NaN
        and :attr:`diverged` is set.
        """
        if self.diverged:
            return np.full(len(layout.STATE), np.nan)
        mj, m, d = self._mj, self.model, self.data
        limit = self.options.v_max
        ctrl = d.ctrl
        ctrl[0] = min(max(float(v[0]), -limit), limit)
        ctrl[1] = min(max(float(v[1]), -limit), limit)
        raw, width = self._raw, self._width
        for _ in range(self.substeps):
            mj.mj_step(m, d)
            raw[self._row] = d.sensordata[:width]  # the contacts at the step's start
            self._row += 1
        if self._row == len(raw):
            self._flush()
        warnings = d.warning
        if sum(warnings[w].number for w in self._warnings) != self._bad:
            self.diverged = True
            return np.full(len(layout.STATE), np.nan)
        return self.state()

    def state(self) -> np.ndarray:
        """x = [θ, ψ, θ̇, ψ̇, φ, φ̇] now."""
        return np.array(self._read(self.data, remember=True)[0])

    def position(self) -> np.ndarray:
        """The axle centre's planar position [X, Y] [m]."""
        return self.data.qpos[:2].copy()

    def _read(self, data, *, remember: bool):
        """(x, frame): our state, and what the acceleration mapping needs of the frame."""
        qw, qx, qy, qz = data.qpos[3:7].tolist()
        r00, r01, r02 = (
            1 - 2 * (qy * qy + qz * qz),
            2 * (qx * qy - qw * qz),
            2 * (qx * qz + qw * qy),
        )
        r10, r11, r12 = (
            2 * (qx * qy + qw * qz),
            1 - 2 * (qx * qx + qz * qz),
            2 * (qy * qz - qw * qx),
        )
        r20, r21, r22 = (
            2 * (qx * qz - qw * qy),
            2 * (qy * qz + qw * qx),
            1 - 2 * (qx * qx + qy * qy),
        )
        phi = math.atan2(-r01, r11)
        cf, sf = math.cos(phi), math.sin(phi)
        psi = math.atan2(r02 * cf + r12 * sf, r00 * cf + r10 * sf)
        sr = max(-1.0, min(1.0, r21))
        cr = math.sqrt(1 - sr * sr)
        psi, phi = _wrap_near(psi, self._psi), _wrap_near(phi, self._phi)
        if remember:
            self._psi, self._phi = psi, phi
        wx, wy, wz = data.qvel[3:6].tolist()  # in the chassis' frame; to the world's:
        ox = r00 * wx + r01 * wy + r02 * wz
        oy = r10 * wx + r11 * wy + r12 * wz
        oz = r20 * wx + r21 * wy + r22 * wz
        roll_dot = ox * cf + oy * sf
        psi_dot = (-ox * sf + oy * cf) / cr
        phi_dot = oz - psi_dot * sr
        hl, hr = data.qpos[self._hinge_q].tolist()
        hdl, hdr = data.qvel[self._hinge_v].tolist()
        x = (psi + (hl + hr) / 2, psi, psi_dot + (hdl + hdr) / 2, psi_dot, phi, phi_dot)
        rotation = ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22))
        return x, (rotation, cf, sf, cr, sr, roll_dot)

    # --- the contact log --------------------------------------------------------------

    def _flush(self) -> None:
        """Reduce the raw contact rows so far to per-sample values."""
        rows = self._row - self._row % self.substeps
        if rows == 0:
            return
        raw = self._raw[:rows].reshape(-1, self.substeps, 2, self._slots, _FIELDS)
        found = raw[..., 0, 0]
        force = raw[..., 1]
        total = force.sum(axis=-1)
        tangential = np.hypot(raw[..., 2], raw[..., 3])
        depth = (-raw[..., 4]).max(axis=-1)  # the deepest contact of a tyre
        slip = np.hypot(raw[..., 6], raw[..., 7])
        with np.errstate(divide="ignore", invalid="ignore"):
            use = np.where(force > 0, tangential / (self.options.friction * force), 0.0)
        use = np.where((force <= 0) & (tangential > 0), np.inf, use)
        per_sample = np.stack(
            [
                total.min(axis=1),
                slip.max(axis=(1, 3)),
                use.max(axis=(1, 3)),
                ((found == 0) | (total <= 0)).any(axis=1),
                np.where(found > 0, depth, 0.0).min(axis=1),
            ],
            axis=1,
        )  # (samples, 5, 2)
        self._reduced.append(per_sample)
        self._raw[: self._row - rows] = self._raw[rows : self._row]
        self._row -= rows

    def contact_log(self) -> ContactLog:
        """The contact log of the samples since :meth:`set_state`."""
        self._flush()
        rows = np.concatenate(self._reduced) if self._reduced else np.zeros((0, 5, 2))
        self._reduced = [rows] if len(rows) else []
        return ContactLog(
            normal=rows[:, 0].copy(),
            slip=rows[:, 1].copy(),
            use=rows[:, 2].copy(),
            lost=rows[:, 3].astype(bool),
            depth=rows[:, 4].copy(),
            penetration=self.penetration,
            friction=self.options.friction,
            sample_period=self.sample_period,
        )

    # --- what the robot measures -----------------------------------------------------

    def readings(self) -> np.ndarray:
        """MuJoCo's own sensors now: y = [gyro_y, acc_x, acc_z, enc_l, enc_r].

        The gyro's pitch rate [rad/s] and the accelerometer's specific force along the
        chassis' x and z [m/s²] at the IMU site, under the voltages held, and the hinge
        angles θ_j − ψ [rad]: what ``twr_sensors`` models, from MuJoCo's contact
        dynamics, without bias or noise. The plant's state is left as it is.
        """
        mj, m, d = self._mj, self.model, self._scratch
        mj.mj_resetData(m, d)
        d.qpos[:], d.qvel[:], d.ctrl[:] = self.data.qpos, self.data.qvel, self.data.ctrl
        d.qacc_warmstart[:] = self.data.qacc_warmstart
        mj.mj_forward(m, d)
        gyro, acc, left, right = (d.sensordata[a : a + 3] for a in self._sensor_at)
        return np.array([gyro[1], acc[0], acc[2], left[0], right[0]])

    # --- accelerations ----------------------------------------------------------------

    def accelerations(self, x=None, v=(0.0, 0.0)) -> np.ndarray:
        """MuJoCo's (θ̈, ψ̈, φ̈) [rad/s²] at a state, under the voltages v [V].

        Parameters
        ----------
        x
            ``None``: the plant's current state, as MuJoCo has it (the tyres' penetration
            and creep included: what a residual test at MuJoCo's own states needs). Else
            a state [θ, ψ, θ̇, ψ̇, φ, φ̇] placed as :meth:`set_state` does; the soft
            contact then starts at its static penetration, which misses a dynamic load by
            a fraction of it.
        v
            [v_l, v_r], clipped to ±v_max.

        The plant's own state and log are left as they are.
        """
        mj, m, d = self._mj, self.model, self._scratch
        if x is None:
            mj.mj_resetData(m, d)
            d.qpos[:], d.qvel[:] = self.data.qpos, self.data.qvel
            d.qacc_warmstart[:] = self.data.qacc_warmstart
        else:
            self._place(d, _vector("x", x, len(layout.STATE)), (0.0, 0.0), self.penetration)
        limit = self.options.v_max
        d.ctrl[:2] = np.clip(_vector("v", v, 2), -limit, limit)
        mj.mj_forward(m, d)
        x_now, (rotation, cf, sf, cr, sr, roll_dot) = self._read(d, remember=False)
        psi_dot, phi_dot = x_now[3], x_now[5]
        rot = np.array(rotation)
        heading = np.array([cf, sf, 0.0])
        lateral = np.array([-sf, cf, 0.0])
        axle = rot[:, 1]
        up = np.array([0.0, 0.0, 1.0])
        # ω = φ̇ e_z + ρ̇ h + ψ̇ a, so ω̇ − ρ̇ ḣ − ψ̇ ȧ = φ̈ e_z + ρ̈ h + ψ̈ a.
        omega_dot = rot @ d.qacc[3:6]  # the world's ω̇ = R ω̇_body (ω × ω = 0)
        heading_dot = phi_dot * np.cross(up, heading)
        axle_dot = np.cross(phi_dot * up + roll_dot * heading, axle)
        rest = omega_dot - roll_dot * heading_dot - psi_dot * axle_dot
        psi_ddot = rest @ lateral / cr
        phi_ddot = rest[2] - psi_ddot * sr
        theta_ddot = psi_ddot + d.qacc[self._hinge_v].mean()
        return np.array([theta_ddot, psi_ddot, phi_ddot])


def _vector(name: str, value, size: int) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise SettingsError(f"{name} must be {size} numbers, got {value!r}") from None
    if array.shape != (size,) or not np.all(np.isfinite(array)):
        raise SettingsError(f"{name} must be {size} finite numbers, got {value!r}")
    return array
