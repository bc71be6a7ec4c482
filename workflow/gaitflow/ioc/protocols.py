"""What the generic IOC algorithms need from a study's direct (inner) problem.

The bilevel and inverse-KKT methods work on any weighted-sum direct problem that offers these
methods; the force-sharing study's ``DirectSolver`` is one.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

__all__ = ["WeightedSolution", "WeightedSolver", "KKTSolver"]


class WeightedSolution(Protocol):
    """A direct-problem solution: the quantities the outer loss compares with data, and success."""

    forces: np.ndarray
    success: bool


class WeightedSolver(Protocol):
    """A direct problem min_z sum_k w_k phi_k(z) with the weights w as parameters."""

    n_k: int

    def solve(self, weights: np.ndarray, warm: Any = None) -> WeightedSolution: ...

    def sensitivity(self, weights: np.ndarray, solution: Any) -> np.ndarray:
        """d(forces)/d(weights) at a solution (implicit differentiation of its KKT system)."""
        ...


class KKTSolver(WeightedSolver, Protocol):
    """A direct problem that also gives its stationarity blocks (for the inverse-KKT method)."""

    n_z: int

    def stationarity_blocks(self, forces: np.ndarray, tol: float = ...) -> dict[str, Any]: ...

    def stats(self) -> dict[str, Any]: ...
