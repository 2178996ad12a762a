"""The paper's printed numbers, eqs. (21)-(22), for the preset ``paper`` .

The paper truncates (−409.718 is printed −409.71), so "4 significant digits" is
checked as a relative error below 5e-4 against the printed value.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from twr_symbolic import cli, parameters
from twr_symbolic.model import linearization, mechanics, symbols

SIG4 = 5e-4

# Eq. (21): rows 3 and 4 of the pitch A matrix, columns [θ, ψ, θ̇, ψ̇].
EQ21_A = {
    (2, 1): -409.71, (2, 2): -162.12, (2, 3): 162.12,
    (3, 1): 269.62, (3, 2): 78.14, (3, 3): -78.14,
}  # fmt: skip
EQ21_B_PRINTED = (175.57, -57.95)
EQ22 = {"A": -95.56, "B": 53.07}


@pytest.fixture(scope="module", params=mechanics.FORMS)
def numeric(request):
    model = linearization.linearize(mechanics.derive(request.param))
    return linearization.evaluate(model, parameters.load("paper"))


@pytest.mark.parametrize("entry", sorted(EQ21_A))
def test_eq21_pitch_A(numeric, entry):
    assert numeric.pitch_A[entry] == pytest.approx(EQ21_A[entry], rel=SIG4)


def test_eq21_kinematic_rows_and_free_wheel_angle(numeric):
    A = numeric.pitch_A
    assert np.array_equal(A[:2], [[0, 0, 1, 0], [0, 0, 0, 1]])
    assert np.array_equal(A[:, 0], np.zeros(4)), "θ itself never appears (eq. 21)"


def test_eq21_B_is_printed_with_transposed_digits(numeric):
    # Errata E10. By eqs. (11)-(12), B = −α/(2β) · (θ̇ column of A): the B of a model
    # with eq. (21)'s A must have the ratio of 162.12 to −78.14, which the printed
    # B (175.57, −57.95) does not. Ours, truncated like the paper's other numbers,
    # is (157.57, −75.95): the printed values with two digits swapped.
    alpha, beta = (
        float(e.subs(symbols.substitutions(parameters.load("paper"))))
        for e in mechanics.motor_constants()
    )
    B = numeric.pitch_B[:, 0]
    np.testing.assert_allclose(B[2:], -alpha / (2 * beta) * numeric.pitch_A[2:, 2], rtol=1e-12)
    printed_ratio = EQ21_B_PRINTED[0] / EQ21_B_PRINTED[1]
    assert abs(printed_ratio - B[2] / B[3]) > 0.9
    truncated = [f"{abs(np.trunc(b * 100) / 100):.2f}" for b in B[2:]]
    assert truncated == ["157.57", "75.95"]
    for ours, printed in zip(truncated, EQ21_B_PRINTED):
        assert sorted(ours) == sorted(f"{abs(printed):.2f}")


def test_eq22_yaw(numeric):
    assert np.array_equal(numeric.yaw_A[:, 0], [0, 0])
    assert numeric.yaw_A[0, 1] == 1
    assert numeric.yaw_A[1, 1] == pytest.approx(EQ22["A"], rel=SIG4)
    assert numeric.yaw_B[1, 0] == pytest.approx(EQ22["B"], rel=SIG4)
    # Eq. (59) prints more digits of the same numbers: 95.5684, 53.0787.
    assert numeric.yaw_A[1, 1] == pytest.approx(-95.5684, rel=1e-6)
    assert numeric.yaw_B[1, 0] == pytest.approx(53.0787, rel=1e-6)


def test_table_i_values_do_not_give_eq22():
    # Why the preset `paper` exists (errata E1): J_phi = M(W² + D²)/2 as printed
    # makes the yaw damping four times smaller than eq. (22).
    numeric = linearization.evaluate(
        linearization.linearize(mechanics.derive("exact")), parameters.load("table-i")
    )
    assert abs(numeric.yaw_A[1, 1] / EQ22["A"] - 1) > 0.5
    assert abs(numeric.pitch_A[2, 2] / EQ21_A[(2, 2)] - 1) > 10 * SIG4


def test_report_json_has_the_spec_keys(capsys):
    assert cli.main(["report", "--params", "paper", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert np.shape(out["pitch"]["A"]) == (4, 4) and np.shape(out["pitch"]["B"]) == (4, 1)
    assert np.shape(out["yaw"]["A"]) == (2, 2) and np.shape(out["yaw"]["B"]) == (2, 1)
    assert out["pitch"]["A"][2][1] == pytest.approx(-409.71, rel=SIG4)
    assert out["yaw"]["B"][1][0] == pytest.approx(53.07, rel=SIG4)
    assert out["state_order"] == ["theta", "psi", "theta_dot", "psi_dot", "phi", "phi_dot"]
