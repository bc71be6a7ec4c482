"""One numpy/CasADi backend shim: the same formula code evaluates numbers (numpy) or builds
CasADi expressions (SX/MX/DM). casadi is imported on the first symbolic use only.

``be = backend_of(*args)`` (CasADi when any argument is a CasADi object) or ``backend("numpy" |
"casadi")``; then ``be.exp``, ``be.log``, ``be.sqrt``, ``be.sinh``, ``be.tanh``, ``be.asin``,
``be.fmin``, ``be.cross``, ``be.dot`` (of 3-vectors), ``be.value`` (an input as the backend's
value), ``be.param`` (a parameter array; a column vector in CasADi) and ``be.vec`` (a 3-vector).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["CasadiBackend", "NumpyBackend", "backend", "backend_of", "is_casadi"]


def is_casadi(x: Any) -> bool:
    """True for CasADi objects (SX, MX, DM, ...), without importing casadi."""
    return type(x).__module__.split(".")[0] == "casadi"


class NumpyBackend:
    exp = staticmethod(np.exp)
    log = staticmethod(np.log)
    sqrt = staticmethod(np.sqrt)
    sinh = staticmethod(np.sinh)
    tanh = staticmethod(np.tanh)
    asin = staticmethod(np.arcsin)
    fmin = staticmethod(np.minimum)
    cross = staticmethod(np.cross)

    @staticmethod
    def value(x: Any) -> Any:
        return np.asarray(x, dtype=float)

    @staticmethod
    def param(p: Any) -> np.ndarray:
        return np.asarray(p, dtype=float)

    @staticmethod
    def vec(x: Any) -> np.ndarray:
        a = np.asarray(x, dtype=float).reshape(-1)
        if a.shape != (3,):
            raise ValueError(f"expected a 3-vector, got shape {np.shape(x)}")
        return a

    @staticmethod
    def dot(a: Any, b: Any) -> Any:
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class CasadiBackend:
    def __init__(self) -> None:
        import casadi as ca  # first symbolic use only

        self.ca = ca
        self.exp, self.log, self.sqrt = ca.exp, ca.log, ca.sqrt
        self.sinh, self.tanh, self.asin = ca.sinh, ca.tanh, ca.asin
        self.fmin, self.cross = ca.fmin, ca.cross

    def value(self, x: Any) -> Any:
        if is_casadi(x):
            return x
        arr = np.asarray(x, dtype=float)
        if arr.ndim > 1:
            raise ValueError(f"CasADi backend: numeric inputs must be scalars or 1-D, got shape {arr.shape}")
        return self.ca.DM(arr) if arr.ndim else float(arr)

    def param(self, p: Any) -> Any:
        return self.ca.DM(np.asarray(p, dtype=float).reshape(-1, 1))

    def vec(self, x: Any) -> Any:
        ca = self.ca
        if isinstance(x, (ca.SX, ca.MX, ca.DM)):
            v = x
        elif isinstance(x, (list, tuple)) and any(isinstance(e, (ca.SX, ca.MX)) for e in x):
            v = ca.vertcat(*x)
        else:
            v = ca.DM(np.asarray(x, dtype=float).reshape(-1))
        if v.shape == (1, 3):
            v = v.T
        if v.shape != (3, 1):
            raise ValueError(f"expected a 3-vector, got shape {v.shape}")
        return v

    dot = staticmethod(NumpyBackend.dot)


_NUMPY = NumpyBackend()
_CASADI: CasadiBackend | None = None


def backend(name: str) -> NumpyBackend | CasadiBackend:
    """The backend named ``"numpy"`` or ``"casadi"``."""
    global _CASADI
    if name == "numpy":
        return _NUMPY
    if name == "casadi":
        if _CASADI is None:
            _CASADI = CasadiBackend()
        return _CASADI
    raise ValueError(f"backend must be 'casadi' or 'numpy', got {name!r}")


def backend_of(*xs: Any) -> NumpyBackend | CasadiBackend:
    """numpy, or CasADi when any argument is a CasADi SX/MX/DM."""
    return backend("casadi" if any(is_casadi(x) for x in xs) else "numpy")
