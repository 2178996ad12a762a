"""Shared fixtures: a seeded random generator and the derived models."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from helpers import HOBBY_ROBOT, TALL_ROBOT, shared_folder, tree

from twr_symbolic import parameters
from twr_symbolic.codegen.export import yaw_flat_transform
from twr_symbolic.design import controllers as design
from twr_symbolic.design import flatness
from twr_symbolic.model import linearization, mechanics, symbols
from twr_symbolic.model.symbols import PITCH_STATE, YAW_STATE


def pytest_collection_modifyitems(config, items):
    """The tests that share a module's fixture run on one worker (``--dist loadgroup``):
    that fixture (a fit, a study, a build) is made once, not once per worker. The slow
    tests are handed out first (the tests of one group together, in their order), so
    that no worker is left with a long test at the end while the other waits."""
    groups = _shared_groups(items)
    unit_of = {nodeid: group or nodeid for nodeid, group in groups.items()}
    first: dict[str, int] = {}
    slow: set[str] = set()
    for position, item in enumerate(items):
        unit = unit_of[item.nodeid]
        first.setdefault(unit, position)
        if item.get_closest_marker("slow"):
            slow.add(unit)
    items.sort(key=lambda item: (unit_of[item.nodeid] not in slow, first[unit_of[item.nodeid]]))
    for item in items:
        if groups[item.nodeid]:
            item.add_marker(pytest.mark.xdist_group(groups[item.nodeid]))


def _shared_groups(items) -> dict[str, str | None]:
    """Each test's group: the tests of a module joined by the module fixtures they use,
    directly or through another test (a test of fixtures a and b joins a's and b's
    groups); ``None`` for a test that uses none."""
    parent: dict[tuple, tuple] = {}

    def root(key):
        while parent.setdefault(key, key) != key:
            key = parent[key]
        return key

    shared = {}
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        names = sorted(
            name for name, defs in (info.name2fixturedefs.items() if info else ())
            if defs and defs[-1].scope == "module"
        )  # fmt: skip
        shared[item.nodeid] = [(item.module.__name__, name) for name in names]
        for key in shared[item.nodeid][1:]:
            parent[root(key)] = root(shared[item.nodeid][0])
    return {
        nodeid: f"{keys[0][0]}:{root(keys[0])[1]}" if keys else None
        for nodeid, keys in shared.items()
    }


@pytest.fixture(scope="session", autouse=True)
def private_cache(tmp_path_factory):
    """Compile into a throw-away cache, never the user's (notebook kernels inherit it),
    one for all the suite's workers: each library is compiled once."""
    cache = shared_folder(tmp_path_factory, "cache", lambda folder: None)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TWR_SYMBOLIC_CACHE", str(cache))
        yield


@pytest.fixture(scope="session", autouse=True)
def committed_generated():
    """The checkout's generated/ as the session found it (the drift check's reference).

    Every command keeps a folder current for the toolkit, so a test that runs one on a
    stale checkout brings generated/ up to date; that fails the session here.
    """
    folder = Path(__file__).resolve().parents[1] / "generated"
    before = tree(folder)
    yield before
    if tree(folder) != before:
        pytest.fail(
            "the tests changed the checkout's generated/: it was stale for this toolkit "
            "(run make regenerate-model and commit it)",
            pytrace=False,
        )


@pytest.fixture(scope="session")
def tall_generated(tmp_path_factory) -> Path:
    """A generated folder for the tall robot, on which backstepping falls on the sine
    (regenerated once for all the suite's workers; tests copy it before they change it)."""
    from twr_symbolic.codegen.regenerate import regenerate

    def build(folder: Path) -> None:
        regenerate(TALL_ROBOT, folder / "generated", log=lambda line: None)

    return shared_folder(tmp_path_factory, "tall", build) / "generated"


@pytest.fixture(scope="session")
def hobby_generated(tmp_path_factory) -> Path:
    """A generated folder for the hobby robot (examples/hobby.toml: its own period,
    supply, driver, sensors and motor constants), regenerated once for all workers."""
    from twr_symbolic.codegen.regenerate import regenerate

    def build(folder: Path) -> None:
        regenerate(HOBBY_ROBOT, folder / "generated", log=lambda line: None)

    return shared_folder(tmp_path_factory, "hobby", build) / "generated"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def exact() -> mechanics.EquationsOfMotion:
    return mechanics.derive("exact")


@pytest.fixture(scope="session")
def paper_form() -> mechanics.EquationsOfMotion:
    return mechanics.derive("paper")


@pytest.fixture(scope="session")
def linear(exact) -> linearization.LinearModel:
    return linearization.linearize(exact)


@pytest.fixture(scope="session")
def paper_params() -> parameters.Parameters:
    return parameters.load("paper")


@pytest.fixture(scope="session")
def paper_design(paper_params) -> design.ControllerDesign:
    return design.design_controllers(paper_params)


@pytest.fixture(scope="session")
def symbolic_sources(paper_design, linear):
    """name → (argument symbols, expressions) of every generated plant, transform and
    law, built from the symbolic results of the design stages directly (not through
    the export). The lumped pairs are checked against these as a whole."""
    d = paper_design
    p = [symbols.SYMBOLS[k] for k in parameters.NAMES]
    x, v = list(mechanics.STATE), list(mechanics.INPUTS)
    yd, phid = sp.Matrix(symbols.PITCH_REFERENCE), sp.Matrix(symbols.YAW_REFERENCE)
    z = sp.Matrix(design.FLAT_STATE)
    yaw_flat = yaw_flat_transform(d)
    x_ref, u_ff = flatness.reference_state(d.flat, yd)
    K4, K2 = sp.symbols("k1:5"), sp.symbols("k1:3")

    def feedback(K, flat, state, ref):
        """u = u_ff − K (x − x_ref), written out here."""
        reference, feedforward = flatness.reference_state(flat, ref)
        return [feedforward - (sp.Matrix([list(K)]) * (sp.Matrix(state) - reference))[0, 0]]

    return {
        "twr_plant_exact": ([x, v, p], mechanics.derive("exact").state_derivative),
        "twr_plant_paper": ([x, v, p], mechanics.derive("paper").state_derivative),
        "twr_plant_rigid": ([x, v, p], mechanics.derive("rigid").state_derivative),
        "twr_plant_linear": ([x, v, p], linear.A * sp.Matrix(x) + linear.B * sp.Matrix(v)),
        "twr_flat_map": ([PITCH_STATE], d.flat.T * PITCH_STATE),
        "twr_flat_inverse": ([z], d.flat.T_inv * z),
        "twr_flat_reference": ([yd], [*x_ref, u_ff]),
        "twr_lqr_pitch": ([PITCH_STATE, yd], feedback(d.lqr_pitch.K[0], d.flat, PITCH_STATE, yd)),
        "twr_lqr_yaw": ([YAW_STATE, phid], feedback(d.lqr_yaw.K[0], yaw_flat, YAW_STATE, phid)),
        "twr_state_feedback_pitch": ([PITCH_STATE, yd, K4], feedback(K4, d.flat, PITCH_STATE, yd)),
        "twr_state_feedback_yaw": ([YAW_STATE, phid, K2], feedback(K2, yaw_flat, YAW_STATE, phid)),
        "twr_backstepping_pitch": ([PITCH_STATE, yd, list(d.pitch.gains)], [d.pitch_law()]),
        "twr_backstepping_yaw": ([YAW_STATE, phid, list(d.yaw.gains)], [d.yaw.law]),
    }
