"""The generated driving commands: a forward speed and a yaw rate into the laws' references.

``twr_drive_references(s, command, settings) -> (s_next, yd, phid)`` (the layout's
``DRIVE_*``), once per sample: each command is followed at a bounded rate (the
acceleration and yaw acceleration of the settings), then smoothed by a critically
damped filter (third order for the speed, second for the yaw rate), so that the
references' derivatives the backstepping laws take, up to y_d⁽⁴⁾ and φ̈_d, are
continuous and a speed step asks for no impulse. Driving at v with ψ = 0 turns the
wheels at θ̇ = v / R, so the flat output y = c·x rises at c_θ v / R (the settings'
``flat_per_metre`` = c_θ / R):

    yd   = [y_d, k v_f, k v̇_f, k v̈_f, k v⃛_f]      (k = c_θ / R),
    phid = [φ_d, r_f, ṙ_f],

v_f, r_f the smoothed speed and yaw rate. A filter with real poles is an average of
its input's past, so the smoothed acceleration stays within the limit. Between samples
the filters, and y_d and φ_d their integrals, advance one RK4 step of h, the limited
commands ramping linearly from one sample's value to the next (no step in v⃛_f).
"""

from __future__ import annotations

import casadi as ca

from .. import layout
from .sx import Exported, named_column

__all__ = ["drive_function", "drive_settings"]


def drive_settings(design, sample_period: float) -> list[float]:
    """The settings (``layout.DRIVE_SETTINGS``) for a design: the default limits
    (``layout.DEFAULT_DRIVE_LIMITS``), the flat output's rise per metre c_θ / R, and
    the robot's sample period."""
    c_theta = float(design.flat.numeric()["c"][layout.PITCH_STATE.index("theta")])
    return [*layout.DEFAULT_DRIVE_LIMITS, c_theta / design.params.R, float(sample_period)]


def drive_function() -> Exported:
    """``twr_drive_references``: one sample of the driving commands' references."""
    s = named_column(layout.DRIVE_STATE)
    command = named_column(layout.DRIVE_COMMAND)
    settings = named_column(layout.DRIVE_SETTINGS)
    get = dict(zip(layout.DRIVE_SETTINGS, ca.vertsplit(settings)))
    a, alpha, w, w_yaw = (get[name] for name in layout.DRIVE_LIMITS)
    k, h = get["flat_per_metre"], get["h"]
    x = dict(zip(layout.DRIVE_STATE, ca.vertsplit(s)))

    def limited(target, now, rate):  # the next value of `now`, at most `rate` h away
        step, most = target - now, rate * h  # comparisons, not fmin/fmax: no C library call
        return now + ca.if_else(step > most, most, ca.if_else(step < -most, -most, step))

    speed_in = limited(command[0], x["speed_limited"], a)
    yaw_in = limited(command[1], x["yaw_rate_limited"], alpha)

    def flow(state, fraction):  # [y_d, v, v', v'', phi_d, r, r'] at a fraction of the sample
        _, v, v1, v2, _, r, r1 = ca.vertsplit(state)
        # The limited commands ramp from their last value to this one over the sample,
        # so the filters' inputs, and the references' highest derivatives, are continuous.
        speed = x["speed_limited"] + fraction * (speed_in - x["speed_limited"])
        yaw = x["yaw_rate_limited"] + fraction * (yaw_in - x["yaw_rate_limited"])
        v3 = w**3 * (speed - v) - 3 * w**2 * v1 - 3 * w * v2
        r2 = w_yaw**2 * (yaw - r) - 2 * w_yaw * r1
        return ca.vertcat(k * v, v1, v2, v3, r, r1, r2)

    moving = ca.vertcat(*(x[n] for n in ("y_d", "speed", "speed_dot", "speed_ddot", "phi_d",
                                         "yaw_rate", "yaw_rate_dot")))  # fmt: skip
    rate = flow(moving, 0)
    yd = ca.vertcat(x["y_d"], k * x["speed"], k * x["speed_dot"], k * x["speed_ddot"], k * rate[3])
    phid = ca.vertcat(x["phi_d"], x["yaw_rate"], x["yaw_rate_dot"])
    k1 = rate
    k2 = flow(moving + h / 2 * k1, 0.5)
    k3 = flow(moving + h / 2 * k2, 0.5)
    k4 = flow(moving + h * k3, 1)
    after = moving + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    y, v, v1, v2, phi, r, r1 = ca.vertsplit(after)
    s_next = ca.vertcat(y, speed_in, v, v1, v2, phi, yaw_in, r, r1)
    function = ca.Function(
        layout.DRIVE_FUNCTION,
        [s, command, settings],
        [s_next, yd, phid],
        ["s", "command", "settings"],
        ["s_next", "yd", "phid"],
    )
    doc = (
        "One sample of the driving commands: s = [" + ", ".join(layout.DRIVE_STATE) + "] "
        "(all 0 at rest), command = [speed [m/s], yaw_rate [rad/s]], settings = ["
        + ", ".join(layout.DRIVE_SETTINGS)
        + "] -> s_next and the laws' references yd[5], "
        "phid[3]: each command followed at most at its acceleration, then smoothed "
        "(critically damped, third order for the speed, second for the yaw rate)"
    )
    return Exported(function, doc)
