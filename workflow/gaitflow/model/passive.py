"""Passive joint torques of OpenSim's ExpressionBasedCoordinateForce (e.g. the double-exponential
limit torques with damping of the Rajagopal example's ExpressionBasedCoordinateForceSet).

OpenSim evaluates the ``expression`` (Lepton syntax) of the coordinate value ``q`` (rad or m) and
speed ``qdot`` to a generalised force (N m or N). :func:`parse_expression` turns such an
expression into a function that works on numbers, numpy arrays and CasADi symbols alike; only
arithmetic, powers, ``exp``/``log``/``sqrt``/``sin``/``cos``/``tanh``/``abs`` and the two variables
are accepted, so a file cannot run code.

:func:`mapped_torque` carries a torque over to a model whose coordinate has the opposite sign
convention (the Rajagopal knee flexes positive, the 2D gait model's knee negative):
tau(q, qd) = s tau_src(s q, s qd) with s = +-1.
"""

from __future__ import annotations

import ast
import operator
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gaitflow.errors import ModelError

__all__ = ["PassiveTorque", "mapped_torque", "parse_expression", "read_expression_forces"]

_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_FUNCTIONS = ("exp", "log", "sqrt", "sin", "cos", "tanh", "abs")


def _call(name: str, value: Any) -> Any:
    """``name(value)`` with numpy for numbers/arrays and CasADi for symbols."""
    import casadi as ca
    import numpy as np

    if isinstance(value, (ca.SX, ca.MX, ca.DM)):
        return ca.fabs(value) if name == "abs" else getattr(ca, name)(value)
    return getattr(np, name)(value)


def parse_expression(expression: str, *, source: str = "expression") -> Callable[[Any, Any], Any]:
    """A function ``(q, qdot) -> value`` of an OpenSim expression string."""
    text = expression.strip().replace("^", "**")  # Lepton writes powers as ^
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        raise ModelError(f"{source}: cannot parse expression {expression!r}: {exc.msg}") from None

    def check(node: ast.AST) -> None:
        if isinstance(node, ast.Expression):
            check(node.body)
        elif isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            check(node.left)
            check(node.right)
        elif isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            check(node.operand)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCTIONS \
                and len(node.args) == 1 and not node.keywords:
            check(node.args[0])
        elif isinstance(node, ast.Name) and node.id in ("q", "qdot"):
            pass
        elif isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            pass
        else:
            raise ModelError(f"{source}: expression {expression!r} uses {ast.dump(node)[:60]!r}; only numbers, q, "
                             f"qdot, + - * / ^ and {', '.join(_FUNCTIONS)} are supported")

    check(tree)

    def evaluate(node: ast.AST, q: Any, qdot: Any) -> Any:
        if isinstance(node, ast.Expression):
            return evaluate(node.body, q, qdot)
        if isinstance(node, ast.BinOp):
            return _BINARY[type(node.op)](evaluate(node.left, q, qdot), evaluate(node.right, q, qdot))
        if isinstance(node, ast.UnaryOp):
            return _UNARY[type(node.op)](evaluate(node.operand, q, qdot))
        if isinstance(node, ast.Call):
            return _call(node.func.id, evaluate(node.args[0], q, qdot))
        if isinstance(node, ast.Name):
            return q if node.id == "q" else qdot
        return float(node.value)

    return lambda q, qdot: evaluate(tree, q, qdot)


@dataclass(frozen=True)
class PassiveTorque:
    """One ExpressionBasedCoordinateForce: its name, coordinate and expression (N m or N)."""

    name: str
    coordinate: str
    expression: str

    def function(self) -> Callable[[Any, Any], Any]:
        return parse_expression(self.expression, source=f"ExpressionBasedCoordinateForce {self.name!r}")


def read_expression_forces(path: str | Path) -> dict[str, PassiveTorque]:
    """The ExpressionBasedCoordinateForces of an .osim or ForceSet .xml file, by coordinate
    (a coordinate with several forces: their expressions summed). An unreadable or malformed file
    is a DataError (file, line, column); a force without coordinate or expression, an expression
    outside the supported syntax, or a file without any such force a ModelError."""
    from gaitflow.io.files import parse_xml, xml_text

    path = Path(path)
    root = parse_xml(path, "OpenSimDocument", "an OpenSim model or force-set file")  # DataError: file, line, column
    out: dict[str, PassiveTorque] = {}
    for node in root.iter("ExpressionBasedCoordinateForce"):
        name = node.get("name", "?")
        coordinate, expression = xml_text(node.find("coordinate")), xml_text(node.find("expression"))
        if not coordinate or not expression:
            raise ModelError(f"{path}: ExpressionBasedCoordinateForce {name!r} needs <coordinate> and <expression>")
        parse_expression(expression, source=f"{path}: ExpressionBasedCoordinateForce {name!r}")  # fail early
        if coordinate in out:
            prev = out[coordinate]
            out[coordinate] = PassiveTorque(f"{prev.name}+{name}", coordinate, f"({prev.expression})+({expression})")
        else:
            out[coordinate] = PassiveTorque(name, coordinate, expression)
    if not out:
        raise ModelError(f"{path}: no ExpressionBasedCoordinateForce found")
    return out


def mapped_torque(torque: Callable[[Any, Any], Any], sign: float) -> Callable[[Any, Any], Any]:
    """The torque on a coordinate defined with the opposite (sign -1) or the same (+1) direction."""
    if sign not in (1, -1, 1.0, -1.0):
        raise ValueError(f"sign must be +1 or -1, got {sign!r}")
    return lambda q, qdot: sign * torque(sign * q, sign * qdot)
