"""The robot as an MJCF (MuJoCo XML) model, from a parameter set.

>>> from twr_symbolic import parameters
>>> xml = mjcf(parameters.load("paper"))            # text; no MuJoCo needed to write it

The model is the robot of the symbolic forms built from rigid bodies and contacts
instead of a rolling constraint::

    world ── floor (a plane; tilted by ``slope``, or with a step at ``step_at``)
      └─ chassis   free joint; frame origin at the axle centre, x forward, y along the
         │         axle towards the left wheel, z up the body
         ├─ wheel_l   hinge about +y at y = +W/2; hinge angle θ_l − ψ (what an encoder reads)
         └─ wheel_r   hinge about +y at y = −W/2; hinge angle θ_r − ψ

Every modelling choice, and why:

* **Inertias are explicit** (``inertiafromgeom="false"``); the geoms only collide and
  draw. The chassis has mass M at L above the axle along its z axis and the principal
  inertias (J_roll, J_psi, J_phi) about its (x, y, z) axes; each wheel has mass m, axle
  inertia J_w and diametral inertia J_wd.
* **Wheels need a diametral inertia of at least J_w/2.** MuJoCo refuses principal
  inertias that break the triangle inequality A + B ≥ C, and a wheel's (J_wd, J_w, J_wd)
  needs 2 J_wd ≥ J_w. When a parameter set has less (the paper's model has J_wd = 0),
  each wheel gets J_w/2 and the excess 2·(J_w/2 − J_wd) is taken off the chassis' roll
  and yaw inertias. The total kinetic energy is unchanged at every state of a rolling
  robot: a wheel's diametral inertia sees only the yaw rate, ½ J_wd φ̇², and the chassis'
  angular velocity in its own axes is (−φ̇ sin ψ, ψ̇, φ̇ cos ψ), so taking Δ off both its
  roll and yaw inertias removes ½ Δ φ̇² whatever ψ. (Only a wheel off the floor, or a
  chassis that rolls about its forward axis, would tell the difference.) A chassis whose
  inertias then break the triangle inequality is no rigid body and is refused.
* **Motors**: the rotor inertia n² J_m is the hinge ``armature`` (½ n² J_m (θ̇_j − ψ̇)²
  on the relative angle, as in the symbolic model); back-EMF and motor friction
  β = n K_t K_b / R_m + f_m are the hinge ``damping``; the voltage drives a ``motor``
  actuator of gear α = n K_t / R_m with ctrl = v_j [V] and ctrlrange ±v_max. A hinge
  actuator acts between chassis and wheel, so the body takes the reaction.
* **Wheel–floor friction f_w** acts on the absolute wheel rate θ̇_j with the floor taking
  the reaction; a hinge's damping sees only the relative rate. A ``general`` actuator
  with a site transmission on the wheel (gear about the axle, no reference site) has
  θ̇_j as its velocity, and its affine bias −f_w θ̇_j is that torque, reacted by the
  world. Both are part of MuJoCo's smooth dynamics, so the integrator evaluates them at
  each of its stages (a force written into ``qfrc_applied`` would be held over a step).
* **Tyres are spheres of radius R**: a sphere's contact point is straight below its
  centre whatever the camber, as in the rolling model (a thin cylinder scrubs and
  lifts an edge as soon as the robot turns).
* **Contact** (explicit floor–tyre ``<pair>``\\ s, the only place a friction reference
  ``solreffriction`` can be given): condim 3, normal and two sliding directions, with
  no torsional or rolling friction, which the rolling model has neither; an elliptic
  (isotropic) cone, high friction by default; impratio 100 makes the friction
  directions 100 times harder than the normal one, so the soft friction barely creeps;
  solref and solreffriction (2 timesteps, 1): the stiffest time constant MuJoCo allows
  at the timestep, critically damped; solimp (0.9, 0.95, 1 mm, 0.5, 2), MuJoCo's
  default impedance. A harder impedance (0.99) is more accurate in straight runs but
  lets a tyre drift out of contact when the robot pitches while turning: MuJoCo omits
  the ±(W/2) ψ̇ φ̇ of J̇v from contact accelerations, and with d ≈ 0.99 the static
  penetration is smaller than what the spring must absorb of it.
* **Integrator RK4** at ``timestep`` (0.25 ms by default, 4 steps per 1 ms sample).
  MuJoCo's implicit integrators (``implicitfast``, its default choice) make the stiff
  hinge damping implicit after the contact solve, so the velocities no longer meet the
  contact the solver aimed at: the rates miss the rolling model by 1e-2 … 1e-1 rad/s.
  RK4 evaluates damping, actuators and contacts at every stage. Newton solver,
  tolerance 1e-10: the contact forces are converged at every step.
* ``alignfree="false"`` keeps the free joint on the chassis frame (the axle centre),
  which the plant's state mapping assumes.

Units: SI throughout (m, kg, s, rad, V); the floor options are in rad and m.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

from .. import layout
from ..errors import InputError, SettingsError, number_setting
from ..parameters import Parameters, recorded

__all__ = [
    "DEFAULT_FRICTION",
    "DEFAULT_STEP_AT",
    "DEFAULT_TIMESTEP",
    "ModelError",
    "Options",
    "inertias",
    "mjcf",
    "motor_constants",
]

#: Coulomb friction of tyre and floor: high, so that nothing slides unless a run lowers it
#: (the laws' first voltage steps need up to ~1.3 for a millisecond).
DEFAULT_FRICTION = 2.0
#: MuJoCo's timestep [s]: 4 RK4 steps per 1 ms controller sample.
DEFAULT_TIMESTEP = 0.25e-3
#: Where a step in the floor starts [m ahead of the origin along +x].
DEFAULT_STEP_AT = 0.3

# Contact and solver settings (see the module's docstring for why these values).
_IMPRATIO = 100.0
_SOLIMP = (0.9, 0.95, 1e-3, 0.5, 2.0)
_TOLERANCE, _ITERATIONS = 1e-10, 100
_STEP_HALF_SIZE = 50.0  # [m] a step's slab: wide and long enough to be the whole floor


class ModelError(InputError):
    """A robot the MuJoCo model cannot represent (the message says which rule it breaks)."""


@dataclass(frozen=True)
class Options:
    """The floor and the numerics of a model, checked (see :func:`mjcf`)."""

    slope: float = 0.0
    step_height: float = 0.0
    step_at: float = DEFAULT_STEP_AT
    friction: float = DEFAULT_FRICTION
    timestep: float = DEFAULT_TIMESTEP
    v_max: float = layout.DEFAULT_V_MAX
    body_contact: bool = True
    imu_height: float | None = None
    imu_forward: float = 0.0

    def __post_init__(self):
        number_setting("slope", self.slope, -0.5, 0.5, unit="rad")
        number_setting("step_height", self.step_height, -0.1, 0.1, unit="m")
        number_setting("step_at", self.step_at, 0.0, 100.0, unit="m", low_open=True)
        number_setting("friction", self.friction, 0.0, 10.0, low_open=True)
        number_setting("timestep", self.timestep, 1e-5, 1e-3, unit="s")
        number_setting("v_max", self.v_max, 0.0, 1e3, unit="V", low_open=True)
        if not isinstance(self.body_contact, bool):
            raise SettingsError(f"body_contact must be True or False, got {self.body_contact!r}")
        if self.imu_height is not None:
            number_setting("imu_height", self.imu_height, 0.0, 10.0, unit="m")
        number_setting("imu_forward", self.imu_forward, -10.0, 10.0, unit="m")
        if self.slope and self.step_height:
            raise SettingsError("a step on a slope is not modelled: give slope or step_height")

    @property
    def normal(self) -> tuple[float, float, float]:
        """The floor's unit normal (the plane rises towards +x by ``slope``)."""
        return (-math.sin(self.slope), 0.0, math.cos(self.slope))


def motor_constants(p: Parameters) -> tuple[float, float]:
    """α = n K_t / R_m [N m/V] and β = n K_t K_b / R_m + f_m [N m s/rad] of each motor."""
    alpha = p.n * p.K_t / p.R_m
    return alpha, alpha * p.K_b + p.f_m


def inertias(p: Parameters) -> dict[str, tuple[float, float, float]]:
    """The principal inertias the model gives the chassis and each wheel [kg m²].

    ``chassis``: (roll, pitch, yaw) about its (x, y, z) axes; ``wheel``: (diametral,
    axle, diametral). A wheel's diametral inertia is at least J_w/2 and what it gains
    is taken off the chassis' roll and yaw inertias (the kinetic energy of a rolling
    robot is unchanged; see the module's docstring).

    The presets ``paper``, ``box`` and ``table-i`` all pass; ``table-i``'s yaw inertia
    M (W² + D²)/2 with a box's roll inertia M (W² + H²)/12 would not (roll + pitch < yaw).

    Raises
    ------
    ModelError
        If the chassis' inertias are then not those of a rigid body.
    """
    diametral = max(p.J_wd, p.J_w / 2)
    excess = 2 * (diametral - p.J_wd)  # both wheels
    chassis = (p.J_roll - excess, p.J_psi, p.J_phi - excess)
    a, b, c = chassis
    if min(chassis) <= 0 or a + b < c or b + c < a or c + a < b:
        moved = (
            f" after moving 2·(J_w/2 − J_wd) = {excess:.6g} kg m² of the wheels' missing "
            "diametral inertia off its roll and yaw"
            if excess
            else ""
        )
        raise ModelError(
            f"{p.label}: the chassis inertias (roll, pitch, yaw) = ({a:.6g}, {b:.6g}, {c:.6g}) "
            f"kg m²{moved} are not those of a rigid body: each must be positive and at most "
            "the sum of the other two (J_roll, J_psi, J_phi disagree, or J_wd is too small "
            "for J_w)"
        )
    return {"chassis": chassis, "wheel": (diametral, p.J_w, diametral)}


def as_parameters(params) -> Parameters:
    """``params`` as :class:`Parameters` (a mapping must name every parameter)."""
    if isinstance(params, Parameters):
        return params
    if isinstance(params, Mapping):
        missing = [name for name in layout.PARAMETERS if name not in params]
        if missing:
            raise ModelError(f"the parameters lack {', '.join(missing)}")
        return recorded(params, "given parameters")
    raise ModelError(f"expected a Parameters (parameters.load), got {type(params).__name__}")


def _f(*values: float) -> str:
    return " ".join(repr(float(v)) for v in values)


def _floor(o: Options, contact: str) -> tuple[str, list[str]]:
    """The floor's geoms (XML) and the names of those the tyres touch."""
    half = _STEP_HALF_SIZE
    slab = f'type="box" {contact} rgba="0.6 0.6 0.7 1"'
    if o.step_height > 0:  # a slab whose top is the floor beyond step_at
        h = o.step_height
        geoms = [
            f'<geom name="floor" type="plane" size="0 0 0.05" {contact} rgba="0.8 0.8 0.8 1"/>',
            f'<geom name="step" {slab} size="{_f(half, half, h / 2)}" '
            f'pos="{_f(o.step_at + half, 0, h / 2)}"/>',
        ]
        return "\n    ".join(geoms), ["floor", "step"]
    if o.step_height < 0:  # the plane lowered by |h|, a slab brings x < step_at back to 0
        h = -o.step_height
        geoms = [
            f'<geom name="floor" type="plane" size="0 0 0.05" pos="{_f(0, 0, -h)}" {contact} '
            'rgba="0.8 0.8 0.8 1"/>',
            f'<geom name="step" {slab} size="{_f(half, half, h / 2)}" '
            f'pos="{_f(o.step_at - half, 0, -h / 2)}"/>',
        ]
        return "\n    ".join(geoms), ["floor", "step"]
    s = o.slope  # a rotation by −s about y tilts the normal towards −x: uphill is +x
    quat = _f(math.cos(s / 2), 0, -math.sin(s / 2), 0)
    geom = (
        f'<geom name="floor" type="plane" size="0 0 0.05" quat="{quat}" {contact} '
        'rgba="0.8 0.8 0.8 1"/>'
    )
    return geom, ["floor"]


def mjcf(
    params: Parameters,
    *,
    slope: float = 0.0,
    step_height: float = 0.0,
    step_at: float = DEFAULT_STEP_AT,
    friction: float = DEFAULT_FRICTION,
    timestep: float = DEFAULT_TIMESTEP,
    v_max: float = layout.DEFAULT_V_MAX,
    body_contact: bool = True,
    imu_height: float | None = None,
    imu_forward: float = 0.0,
) -> str:
    """The MJCF model of a robot, as XML text.

    Parameters
    ----------
    params
        The robot (:func:`twr_symbolic.parameters.load`); its body inertias are
        (J_roll, J_psi, J_phi) and its wheels' (J_wd, J_w, J_wd), see :func:`inertias`.
    slope
        [rad], |slope| ≤ 0.5: the floor tilted about the world y axis, uphill towards +x.
        The plane passes through the origin; gravity stays along −z.
    step_height
        [m], |step_height| ≤ 0.1: a step up (> 0) or down (< 0) across the whole floor
        at x = ``step_at``. Not together with a slope.
    step_at
        [m] > 0: where the step is, ahead of the origin along +x.
    friction
        Coulomb friction coefficient of tyre and floor, in (0, 10].
    timestep
        MuJoCo's RK4 step [s], in [1e-5, 1e-3]; the contact time constants are twice
        it, the stiffest MuJoCo allows.
    v_max
        The motors' ctrlrange ±v_max [V].
    body_contact
        Whether the chassis' box collides with the floor (a fall ends on the floor);
        without it the body can hang below the axle.
    imu_height, imu_forward
        The IMU site's place on the chassis [m]: up its z axis from the axle (default L,
        the centre of mass) and along its x axis (default 0); its gyro and
        accelerometer read there. Inside the body: [0, H] and [−D/2, D/2].

    Returns
    -------
    str
        The XML, its choices commented in it; ``mujoco.MjModel.from_xml_string`` reads it.

    Raises
    ------
    ModelError
        A robot whose chassis is no rigid body once the wheels have their least
        diametral inertia (:func:`inertias`).
    twr_symbolic.errors.SettingsError
        An option out of its range.
    """
    p = as_parameters(params)
    o = Options(
        slope, step_height, step_at, friction, timestep, v_max, body_contact,
        imu_height, imu_forward,
    )  # fmt: skip
    imu = (o.imu_forward, 0.0, p.L if o.imu_height is None else o.imu_height)
    if not (0 <= imu[2] <= p.H and abs(imu[0]) <= p.D / 2):
        raise SettingsError(
            f"the IMU at height {imu[2]:g} m, forward {imu[0]:g} m is outside the body of "
            f"{p.label} (height in [0, {p.H:g}] m, forward within ±{p.D / 2:g} m)"
        )
    alpha, beta = motor_constants(p)
    inertia = inertias(p)
    chassis, wheel = inertia["chassis"], inertia["wheel"]
    excess = p.J_roll - chassis[0]
    timeconst = 2 * o.timestep
    solid = 'contype="1" conaffinity="1"' if o.body_contact else 'contype="0" conaffinity="0"'
    floor, grounds = _floor(o, f'friction="{_f(o.friction, 0.005, 0.0001)}" condim="3" {solid}')
    pair = (
        f'condim="3" friction="{_f(o.friction, o.friction, 0, 0, 0)}" '
        f'solref="{_f(timeconst, 1)}" solreffriction="{_f(timeconst, 1)}" solimp="{_f(*_SOLIMP)}"'
    )
    pairs = "\n    ".join(
        f'<pair geom1="{g}" geom2="tyre_{side}" {pair}/>' for side in "lr" for g in grounds
    )
    slots = len(grounds)  # a tyre at a step's edge touches both floor and step
    floor_friction = "".join(
        f"""
    <general name="floor_{side}" site="axle_{side}" gear="0 0 0 0 1 0" gainprm="0"
             biastype="affine" biasprm="{_f(0, 0, -p.f_w)}" ctrllimited="false"/>"""
        for side in "lr"
        if p.f_w > 0
    )
    workaround = (
        f"""
           Each wheel's diametral inertia is raised from J_wd = {p.J_wd:.6g} to J_w/2 (the
           least MuJoCo accepts); the {excess:.6g} kg m^2 both wheels gain is taken off
           the roll and yaw here, which keeps the kinetic energy of a rolling robot."""
        if excess
        else ""
    )
    wheels = "".join(
        f"""
      <body name="wheel_{side}" pos="{_f(0, y, 0)}">
        <joint name="hinge_{side}" type="hinge" axis="0 1 0" armature="{_f(p.n**2 * p.J_m)}"
               damping="{_f(beta)}"/>
        <inertial pos="0 0 0" mass="{_f(p.m)}" diaginertia="{_f(*wheel)}"/>
        <site name="axle_{side}"/>
        <geom name="tyre_{side}" type="sphere" size="{_f(p.R)}" contype="0" conaffinity="0"
              rgba="0.1 0.1 0.1 1"/>
      </body>"""
        for side, y in (("l", p.W / 2), ("r", -p.W / 2))
    )
    motors = "".join(
        f"""
    <motor name="motor_{side}" joint="hinge_{side}" gear="{_f(alpha)}"
           ctrlrange="{_f(-o.v_max, o.v_max)}"/>"""
        for side in "lr"
    )
    contact_sensors = "".join(
        f"""
    <contact name="contact_{side}" geom2="tyre_{side}" num="{slots}"
             data="found force dist linvel"/>"""
        for side in "lr"
    )
    return f"""<mujoco model="twr {p.label} ({p.digest()[7:19]})">
  <!-- Generated by twr-symbolic from the parameter set {p.label}
       ({p.digest()}); see twr_symbolic.physics.mjcf for every choice. SI units. -->
  <compiler angle="radian" inertiafromgeom="false" alignfree="false" autolimits="true"/>

  <!-- RK4 at {o.timestep:g} s: damping, actuators and contacts at every stage (the implicit
       integrators break the contact with the stiff hinge damping). -->
  <option timestep="{_f(o.timestep)}" integrator="RK4" gravity="{_f(0, 0, -p.g)}"
          solver="Newton" tolerance="{_f(_TOLERANCE)}" iterations="{_ITERATIONS}"
          cone="elliptic" impratio="{_f(_IMPRATIO)}"/>

  <worldbody>
    <!-- The floor: slope {o.slope:g} rad (uphill +x), step {o.step_height:g} m at
         x = {o.step_at:g} m. The tyres touch it through the <pair>s below. -->
    {floor}
    <light pos="0 0 3" dir="0 0 -1"/>

    <body name="chassis" pos="{_f(0, 0, p.R)}">
      <freejoint name="root"/>
      <!-- Body: mass M, centre of mass L above the axle; principal inertias about
           (x roll, y pitch, z yaw) = (J_roll, J_psi, J_phi) = ({p.J_roll:.6g}, {p.J_psi:.6g},
           {p.J_phi:.6g}) kg m^2.{workaround} -->
      <inertial pos="{_f(0, 0, p.L)}" mass="{_f(p.M)}" diaginertia="{_f(*chassis)}"/>
      <geom name="body" type="box" size="{_f(p.D / 2, 0.4 * p.W, p.H / 2)}"
            pos="{_f(0, 0, p.H / 2)}" {solid} rgba="0.2 0.4 0.8 1"/>
      <site name="imu" pos="{_f(*imu)}"/>
      <!-- Wheels: hinge angle = theta_j - psi; armature n^2 J_m (the rotor), damping
           beta = n K_t K_b / R_m + f_m = {beta:.6g} N m s/rad (back-EMF, friction). -->{wheels}
    </body>
  </worldbody>

  <!-- Tyre-floor contacts: spheres, condim 3 (no torsional or rolling friction),
       friction {o.friction:g}, elliptic cone, impratio {_IMPRATIO:g}; solref and
       solreffriction ({timeconst:g} s, 1) = 2 timesteps, critically damped; MuJoCo's
       default impedance solimp {_SOLIMP} (a harder one lets a tyre drift off the floor
       when the robot pitches while turning). -->
  <contact>
    {pairs}
  </contact>

  <!-- Motors: torque alpha v_j on the hinge, alpha = n K_t / R_m = {alpha:.6g} N m/V,
       ctrl = v_j [V] within +-{o.v_max:g} V. Wheel-floor friction f_w = {p.f_w:g} N m s/rad:
       a site actuator whose velocity is the absolute wheel rate, bias -f_w theta_dot_j. -->
  <actuator>{motors}{floor_friction}
  </actuator>

  <!-- The contact log (per tyre: found, force in the contact frame, distance (< 0: the
       penetration) and slip velocity in the contact frame)
       and what a robot measures: the encoders (hinge angles), a gyro and an
       accelerometer (the specific force) at the IMU's site. -->
  <sensor>{contact_sensors}
    <jointpos name="encoder_l" joint="hinge_l"/>
    <jointpos name="encoder_r" joint="hinge_r"/>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
  </sensor>
</mujoco>
"""


def options(**given) -> Options:
    """The checked :class:`Options` of :func:`mjcf`'s keywords (unknown names refused)."""
    known = set(asdict(Options()))
    unknown = sorted(set(given) - known)
    if unknown:
        raise SettingsError(
            f"unknown MuJoCo option {unknown[0]!r} (known: {', '.join(sorted(known))})"
        )
    return Options(**given)
