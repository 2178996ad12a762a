"""Hand-written references the benchmarks compare the generated code against.

* :func:`handwritten_plant`: the exact plant written directly in CasADi SX the way a
  careful engineer would (shared sin/cos, each parameter product once, Cramer's rule
  on the 2x2 pitch block); its operation count is the bar for ``twr_plant_exact``.
* :func:`run_floor`: ``bench/c/floor.c``, a hand-written C RK4 loop of the same plant
  and of the backstepping laws at zero references (linear in the state, coefficients
  from :func:`backstepping_coefficients`): the floor for our closed loop.

``python bench/handwritten.py`` checks both against the generated code and times the
floor against ``cloop.run``.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import statistics
import time
from pathlib import Path

import casadi as ca
import numpy as np
from counting import arithmetic_operations

from twr_symbolic import compiler, generated, layout, runtime
from twr_symbolic.runtime import cloop
from twr_symbolic.studies import scenarios

_N_P = len(layout.PARAMETERS)  # the hand-written exact plant reads the first 18

__all__ = [
    "arithmetic_operations",
    "backstepping_coefficients",
    "floor_library",
    "handwritten_plant",
    "run_floor",
]

FLOOR_SOURCE = Path(__file__).resolve().parent / "c" / "floor.c"
_double_p = ctypes.POINTER(ctypes.c_double)


def handwritten_plant() -> ca.Function:
    """The exact plant, hand-written in CasADi SX.

    Returns
    -------
    casadi.Function
        ``handwritten_plant_exact``: (x[6], v[2], p) -> xdot[6], the signature of
        the generated ``twr_plant_exact``. Parameter products are part of the graph
        (p is an input), each written once.
    """
    x, v, p = ca.SX.sym("x", 6), ca.SX.sym("v", 2), ca.SX.sym("p", _N_P)
    theta_dot, psi_dot, phi_dot = x[2], x[3], x[5]
    v_l, v_r = v[0], v[1]
    g, m, R, J_w, M, W = (p[i] for i in range(6))
    L, J_psi, J_phi, J_m, R_m, K_b, K_t, n, f_m, f_w = (p[i] for i in range(8, 18))

    # Parameter-only combinations.
    jn2 = J_m * n**2
    two_jn2 = 2 * jn2
    r2 = R**2
    wheel = jn2 + J_w + m * r2  # one wheel's inertia at the axle, motor included: M11 and M33
    a11 = 2 * wheel + M * r2
    ml = M * L
    mlr, ml2, mlg = ml * R, ml * L, ml * g
    a22 = two_jn2 + J_psi + ml2
    a11_a22 = a11 * a22
    ratio = W / R
    half_ratio = 0.5 * ratio
    w = half_ratio * ratio  # W^2 / (2 R^2)
    m33_0 = w * wheel + J_phi
    kt = K_t * n / R_m  # torque per volt
    beta = K_b * kt + f_m  # back-EMF and bearing damping of one motor
    beta2, fw2 = 2 * beta, 2 * f_w
    kw = kt * half_ratio
    cy = (beta + f_w) * w

    # State-dependent terms.
    s, c = ca.sin(x[1]), ca.cos(x[1])
    a12 = mlr * c - two_jn2
    det = a11_a22 - a12**2
    m33 = m33_0 + ml2 * s**2
    ku = kt * (v_l + v_r)
    damping = beta2 * (psi_dot - theta_dot)
    mlrs, ml2sc, phi_dot2 = mlr * s, ml2 * (s * c), phi_dot**2
    f1 = ku + mlrs * (phi_dot2 + psi_dot**2) + damping - fw2 * theta_dot
    f2 = ml2sc * phi_dot2 + mlg * s - damping - ku
    f3 = kw * (v_r - v_l) - phi_dot * (cy + 2 * psi_dot * ml2sc + mlrs * theta_dot)

    xdot = ca.vertcat(
        theta_dot,
        psi_dot,
        (a22 * f1 - a12 * f2) / det,  # Cramer's rule, one determinant
        (a11 * f2 - a12 * f1) / det,
        phi_dot,
        f3 / m33,
    )
    return ca.Function("handwritten_plant_exact", [x, v, p], [xdot], ["x", "v", "p"], ["xdot"])


def backstepping_coefficients(directory=None) -> tuple[np.ndarray, np.ndarray]:
    """The backstepping laws at their default gains and zero references, as linear gains.

    Returns
    -------
    (pitch_gain, yaw_gain)
        u1 = pitch_gain · [θ, ψ, θ̇, ψ̇] and u2 = yaw_gain · [φ, φ̇], read off the
        generated laws at the unit vectors.

    Raises
    ------
    RuntimeError
        If the laws are not linear in the state at zero references (checked at
        random points), which would make the floor a different controller.
    """
    gains = runtime.controller_gains("backstepping", directory)
    laws = (
        generated.load("twr_backstepping_pitch", directory=directory),
        generated.load("twr_backstepping_yaw", directory=directory),
    )
    rng = np.random.default_rng(0)
    coefficients = []
    for law, c, n_ref in zip(laws, gains, (5, 3)):
        size, zero_ref = law.size1_in(0), np.zeros(n_ref)

        def u(state, law=law, c=c, zero_ref=zero_ref):
            return float(law(state, zero_ref, c))

        k = np.array([u(e) for e in np.eye(size)])
        scale = np.abs(k).max()
        errors = [abs(u(np.zeros(size)))]
        for _ in range(5):
            point, a = rng.uniform(-1, 1, size), rng.uniform(-3, 3)
            errors += [abs(u(a * point) - a * u(point)), abs(u(point) - k @ point)]
        if max(errors) > 1e-12 * scale:
            raise RuntimeError(f"{law.name()} is not linear at zero references: {max(errors):.1e}")
        coefficients.append(k)
    return coefficients[0], coefficients[1]


@functools.cache
def floor_library() -> ctypes.CDLL:
    """``bench/c/floor.c`` compiled with the generated code's flags (cached by content).

    The flags are :func:`twr_symbolic.compiler.compile_flags` (``-std=c99 -pedantic
    -Wall -Wextra -Werror -O2 -fPIC -shared -fno-semantic-interposition``), so the
    floor and the generated code meet the same compiler settings.
    """
    source = FLOOR_SOURCE.read_bytes()
    build = " ".join([os.environ.get("CC", "cc"), *compiler.compile_flags()]).encode()
    digest = hashlib.sha256(build + source).hexdigest()[:20]
    library = generated.cache_directory() / f"floor-{digest}" / "libfloor.so"
    if not library.is_file():
        compiler.compile_c([FLOOR_SOURCE], library, extra_flags=["-lm"])
    lib = ctypes.CDLL(str(library))
    lib.floor_run.restype = ctypes.c_long
    lib.floor_run.argtypes = [
        _double_p, _double_p, _double_p, _double_p, ctypes.c_long, ctypes.c_double,
        ctypes.c_int, ctypes.c_double, _double_p, ctypes.POINTER(ctypes.c_int),
    ]  # fmt: skip
    return lib


def _pointer(array: np.ndarray):
    return array.ctypes.data_as(_double_p)


def run_floor(
    p, pitch_gain, yaw_gain, x0, n: int, h: float = 1e-3, substeps: int = 1, v_max: float = 8.0
) -> tuple[np.ndarray, int, bool]:
    """n samples of the hand-written C loop from x0 (6), the position starting at 0.

    Parameters
    ----------
    p
        The plant's parameters (order of ``parameters.NAMES``; the exact form uses the
        first 18).
    pitch_gain, yaw_gain
        Linear gains (4) and (2): u1 = pitch_gain · x[:4], u2 = yaw_gain · x[4:].
    x0
        Initial state [θ, ψ, θ̇, ψ̇, φ, φ̇].
    n, h, substeps, v_max
        Samples, sample period [s], RK4 steps per sample, voltage limit [V].

    Returns
    -------
    (final_state, samples_done, fell)
        final_state (8,) = [x, X, Y] after the last sample done; the run stops at the
        first sample with |ψ| > π/2.
    """
    p, pitch_gain, yaw_gain, x0 = (
        np.ascontiguousarray(a, dtype=float) for a in (p, pitch_gain, yaw_gain, x0)
    )
    if (p.shape, pitch_gain.shape, yaw_gain.shape, x0.shape) != ((_N_P,), (4,), (2,), (6,)):
        raise ValueError(f"expected p ({_N_P},), pitch_gain (4,), yaw_gain (2,) and x0 (6,)")
    final, fell = np.zeros(8), ctypes.c_int(0)
    done = floor_library().floor_run(
        _pointer(p), _pointer(pitch_gain), _pointer(yaw_gain), _pointer(x0), n, h, substeps,
        v_max, _pointer(final), ctypes.byref(fell),
    )  # fmt: skip
    if done < 0:
        raise ValueError(f"floor_run rejected n={n}, substeps={substeps}")
    return final, int(done), bool(fell.value)


def plant_differences(f, g, p_nominal, points: int = 1000, seed: int = 2) -> tuple[float, float]:
    """How far two plants (x, v, p) -> xdot are apart on random points.

    Points: angles in [-1, 1], rates in [-5, 5], v in [-8, 8], p = p_nominal times
    uniform(0.8, 1.2).

    Returns
    -------
    (normwise, elementwise)
        max over points of max|f - g| / max|g| (relative to the point's largest
        acceleration), and max over points and outputs of |f - g| / max(|f|, |g|);
        the second is larger where an output is a small difference of large terms.
    """
    rng = np.random.default_rng(seed)
    normwise = elementwise = 0.0
    for _ in range(points):
        angles, rates = rng.uniform(-1, 1, 3), rng.uniform(-5, 5, 3)
        x = np.array([angles[0], angles[1], rates[0], rates[1], angles[2], rates[2]])
        v, p = rng.uniform(-8, 8, 2), p_nominal * rng.uniform(0.8, 1.2, _N_P)
        a, b = f(x, v, p).full().ravel(), g(x, v, p).full().ravel()
        diff, scale = np.abs(a - b), np.maximum(np.abs(a), np.abs(b))
        normwise = max(normwise, diff.max() / np.abs(b).max())
        elementwise = max(elementwise, (diff[scale > 0] / scale[scale > 0]).max(initial=0.0))
    return float(normwise), float(elementwise)


def main() -> None:
    ours, mine = generated.load("twr_plant_exact"), handwritten_plant()
    print(f"operations: handwritten_plant_exact {arithmetic_operations(mine)}, "
          f"generated twr_plant_exact {arithmetic_operations(ours)}")  # fmt: skip
    p = generated.parameter_vector(scenarios.design_parameters())
    normwise, elementwise = plant_differences(mine, ours, p)
    print(f"plant difference on 1000 points: {normwise:.1e} of the largest acceleration, "
          f"{elementwise:.1e} elementwise")  # fmt: skip

    pitch_gain, yaw_gain = backstepping_coefficients()
    gains = runtime.controller_gains("backstepping")
    print(f"backstepping at c = {gains[0]}, {gains[1]} as linear gains: "
          f"pitch {pitch_gain}, yaw {yaw_gain}")  # fmt: skip

    def compare(x0, n, substeps):
        """Final states of the floor and of cloop.run, their largest difference, absolute
        and relative to the largest excursion over our run among the states of its unit
        (angles, rates, positions: a state that stays at rounding noise, like the yaw
        here, is measured against the angles or rates that do move)."""
        settings = runtime.LoopSettings(plant="exact", controller="backstepping", substeps=substeps)
        tr = cloop.run(x0, np.zeros((n, 5)), np.zeros((n, 3)), settings, p, gains)
        final, done, fell = run_floor(p, pitch_gain, yaw_gain, x0, n, 1e-3, substeps)
        assert (done, fell) == (len(tr.v), tr.status == "fell"), (done, fell, tr.status)
        states = np.hstack([tr.x, tr.position])
        diff, excursion = np.abs(final - states[-1]), np.abs(states).max(0)
        scale = np.empty(8)
        for unit in ([0, 1, 4], [2, 3, 5], [6, 7]):
            scale[unit] = excursion[unit].max()
        return final, states[-1], done, diff.max(), (diff / scale).max()

    x0 = np.array([0.0, 0.1, 0, 0, 0, 0])
    final, theirs, done, absolute, relative = compare(x0, 10_000, 1)
    print(f"x0 = {x0}, 10 s, 1 substep: {done} samples")
    print(f"  final floor {final}")
    print(f"  final ours  {theirs}")
    print(f"  max |floor - ours| = {absolute:.1e} ({relative:.1e} of the excursion)")
    # The run above decays to ~1e-44: also compare saturating, turning and falling runs.
    for x0 in ([0.5, 0.3, 2, -1, 0.5, 3], [0, 0.6, 0, 0, 0, 0]):
        for n, substeps in ((200, 1), (10_000, 1), (10_000, 2)):
            *_, done, absolute, relative = compare(np.array(x0, float), n, substeps)
            print(f"x0 = {x0}, n = {n}, {substeps} substeps: {done} samples, "
                  f"|floor - ours| {absolute:.1e} ({relative:.1e} of the excursion)")  # fmt: skip

    # Timing: the raw C call of the floor vs our public closed loop, alternating.
    n, x0 = 10_000, np.array([0.0, 0.1, 0, 0, 0, 0])
    settings = runtime.LoopSettings(plant="exact", controller="backstepping", substeps=1)
    yd, phid = np.zeros((n, 5)), np.zeros((n, 3))
    lib, args = floor_library(), [np.ascontiguousarray(a) for a in (p, pitch_gain, yaw_gain, x0)]
    final, fell = np.zeros(8), ctypes.c_int(0)
    pointers = [*map(_pointer, args), n, 1e-3, 1, settings.v_max, _pointer(final)]
    calls = {
        "floor_run (raw ctypes call)": lambda: lib.floor_run(*pointers, ctypes.byref(fell)),
        "cloop.run": lambda: cloop.run(x0, yd, phid, settings, p, gains),
    }
    times = {name: [] for name in calls}
    for _ in range(21):
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - start)
    for name, samples in times.items():
        median, low, high = (
            1e3 * t for t in (statistics.median(samples), min(samples), max(samples))
        )
        print(f"{name}: median {median:.3f} ms (min {low:.3f}, max {high:.3f}), 10 s, 1 substep")


if __name__ == "__main__":
    main()
