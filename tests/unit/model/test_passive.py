"""Passive joint torques (ExpressionBasedCoordinateForce): the expression parser against hand
values, its refusal of anything but arithmetic, the sign mapping between coordinate conventions
(the torques in the adaptive-IOC study's 2D gait OCP: tests/unit/studies/adaptive_ioc/test_passive_torques.py)."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gaitflow.errors import DataError, ModelError
from gaitflow.model.passive import mapped_torque, parse_expression, read_expression_forces

DATA = Path(__file__).resolve().parents[3] / "data"
RAJAGOPAL_FORCES = DATA / "opensim_rajagopal_walk/subject_walk_scaled_ExpressionBasedCoordinateForceSet.xml"


def _knee(q: float, qd: float) -> float:  # the Rajagopal file's knee_angle_r, written out by hand
    return 6.09 * np.exp(33.94 * (-q - 0.13)) - 11.03 * np.exp(-11.33 * (-q + 2.40)) - 0.1 * qd


def test_rajagopal_knee_expression_by_hand_in_numpy_and_casadi() -> None:
    forces = read_expression_forces(RAJAGOPAL_FORCES)
    assert {"hip_flexion_r", "knee_angle_l", "ankle_angle_r", "mtp_angle_l"} <= set(forces)
    knee = forces["knee_angle_r"].function()
    q = np.array([-0.2, 0.0, 0.7, 2.3])
    np.testing.assert_allclose(knee(q, 0.5 * q), _knee(q, 0.5 * q), rtol=1e-14)
    x = ca.SX.sym("q")
    f = ca.Function("f", [x], [knee(x, 2.0 * x)])
    assert float(f(0.3)) == pytest.approx(_knee(0.3, 0.6), rel=1e-14)
    assert forces["ankle_angle_r"].function()(0.4, 2.0) == pytest.approx(-0.2)


@pytest.mark.parametrize("text", ["__import__('os').system('true')", "q.real", "open(q)", "lambda: 1", "q if 1 else 2",
                                  "exp(q, 2)", "q +"])
def test_anything_but_arithmetic_is_refused(text: str) -> None:
    with pytest.raises(ModelError, match="expression"):
        parse_expression(text)


def test_powers_and_functions() -> None:
    f = parse_expression("2^3*q - sqrt(abs(qdot)) + tanh(0)")
    assert f(1.0, -4.0) == pytest.approx(8.0 - 2.0)


def test_sign_mapping_mirrors_the_torque() -> None:
    """A knee that flexes negative (2D model) gets tau(q, qd) = -tau_raj(-q, -qd)."""
    mapped = mapped_torque(_knee, -1.0)
    assert mapped(-0.7, -0.2) == pytest.approx(-_knee(0.7, 0.2), rel=1e-14)
    assert mapped_torque(_knee, 1.0)(0.3, 0.1) == _knee(0.3, 0.1)
    with pytest.raises(ValueError):
        mapped_torque(_knee, 2.0)


def test_missing_or_empty_files_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="absent.xml.*cannot read"):  # the readers' common file errors
        read_expression_forces(tmp_path / "absent.xml")
    broken = tmp_path / "broken.xml"
    broken.write_text("<OpenSimDocument>\n<ForceSet>\n</OpenSimDocument>\n")
    with pytest.raises(DataError, match=r"broken.xml:3:"):
        read_expression_forces(broken)
    empty = tmp_path / "empty.xml"
    empty.write_text("<OpenSimDocument><ForceSet/></OpenSimDocument>")
    with pytest.raises(ModelError, match="no ExpressionBasedCoordinateForce"):
        read_expression_forces(empty)
