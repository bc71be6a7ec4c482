"""Initial guesses for collocation problems: trajectories on the N + 1 mesh points.

Every function returns ``name -> (rows, N + 1)`` arrays for :meth:`OCP.solve`'s ``guess``:

- :func:`from_data`: data at all frames (interpolated onto the mesh);
- :func:`decimated`: every k-th data frame, linearly interpolated in between;
- :func:`mean_values`: the data mean of each row, constant over the mesh;
- :func:`random_sinusoids`: seeded sinusoids of random amplitude (bounded per row) and phase about
  a centre value;
- :func:`from_solution`: a previous solution interpolated onto a new mesh (mesh continuation);
- :func:`collocation_values`: a solution's trajectories on all its collocation points (Hermite-
  Simpson midpoints included), from its decision vector.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from gaitflow.ocp.transcription import OCP, Solution

__all__ = ["collocation_values", "decimated", "from_data", "from_solution", "mean_values", "random_sinusoids"]


def _mesh(n_intervals: int) -> np.ndarray:
    return np.linspace(0.0, 1.0, n_intervals + 1)


def from_data(time: np.ndarray, values: Mapping[str, np.ndarray], n_intervals: int) -> dict[str, np.ndarray]:
    """Data ``name -> (rows, n_frames)`` sampled at ``time`` (s), interpolated onto the mesh."""
    time = np.asarray(time, dtype=float)
    s = (time - time[0]) / (time[-1] - time[0])
    mesh = _mesh(n_intervals)
    return {k: np.vstack([np.interp(mesh, s, row) for row in np.atleast_2d(v)]) for k, v in values.items()}


def decimated(time: np.ndarray, values: Mapping[str, np.ndarray], n_intervals: int,
              every: int = 10) -> dict[str, np.ndarray]:
    """Every ``every``-th frame (and the last), linearly interpolated onto the mesh."""
    idx = np.unique(np.r_[np.arange(0, len(time), every), len(time) - 1])
    return from_data(np.asarray(time)[idx], {k: np.atleast_2d(v)[:, idx] for k, v in values.items()}, n_intervals)


def mean_values(values: Mapping[str, np.ndarray], n_intervals: int) -> dict[str, np.ndarray]:
    """Each row's mean, constant over the mesh."""
    return {k: np.repeat(np.atleast_2d(v).mean(axis=1, keepdims=True), n_intervals + 1, axis=1)
            for k, v in values.items()}


def random_sinusoids(centre: Mapping[str, np.ndarray], amplitude: Mapping[str, Sequence[float] | float],
                     n_intervals: int, *, seed: int, periods: float = 1.0) -> dict[str, np.ndarray]:
    """centre + a sin(2 pi periods s + phi), a ~ U(0, amplitude) and phi ~ U(0, 2 pi) per row,
    s in [0, 1] over the mesh; ``centre`` rows may be constants or (rows, N + 1) arrays."""
    rng = np.random.default_rng(seed)
    mesh = _mesh(n_intervals)
    out = {}
    for k, c in centre.items():
        c = np.atleast_1d(np.asarray(c, dtype=float))
        rows = c.shape[0]
        base = c[:, None] if c.ndim == 1 else c
        amp = np.broadcast_to(np.asarray(amplitude[k], dtype=float), (rows,))
        a = rng.uniform(0.0, 1.0, rows) * amp
        phase = rng.uniform(0.0, 2 * np.pi, rows)
        out[k] = base + a[:, None] * np.sin(2 * np.pi * periods * mesh[None, :] + phase[:, None])
    return out


def collocation_values(ocp: OCP, solution: Solution) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(times, name -> (rows, n_points)): the states and controls of a solution of ``ocp`` on all
    its collocation points (Hermite-Simpson: mesh points and midpoints), unscaled from the decision
    vector ``solution.raw["x"]``."""
    x = np.asarray(solution.raw["x"], dtype=float)
    n_pts = ocp.mesh_times().size
    out, start = {}, 0
    for blocks in (ocp._states, ocp._controls):  # the declared blocks (same package)
        size = sum(b.size for b in blocks)
        values = x[start:start + size * n_pts].reshape((size, n_pts), order="F")
        start += size * n_pts
        k = 0
        for b in blocks:
            out[b.name] = values[k:k + b.size] * b.nominal[:, None]
            k += b.size
    return ocp.mesh_times(solution.final_time), out


def from_solution(solution: Solution, n_intervals: int, *, ocp: OCP | None = None) -> dict[str, np.ndarray]:
    """A previous solution's states and controls interpolated onto a mesh of ``n_intervals``
    (mesh continuation). With the solution's ``ocp``, from all its collocation points (midpoints
    included, twice the resolution of Hermite-Simpson's mesh) onto the 2 n_intervals + 1 points of
    a Hermite-Simpson mesh of ``n_intervals`` (a uniform grid that :meth:`OCP.initial_guess` takes
    as it is, or interpolates); otherwise from its mesh points onto the N + 1 mesh points."""
    if ocp is not None and "x" in solution.raw:
        time, values = collocation_values(ocp, solution)
        return from_data(time, values, 2 * n_intervals)
    values = {**solution.states, **solution.controls}
    return from_data(solution.time, values, n_intervals)
