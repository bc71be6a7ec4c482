"""Batched path lengths (gaitflow.muscles.batch) against the scalar path_length and OpenSim.

The batched code is the scalar algorithm over arrays, with the same operations in the same order
and the C library's transcendental functions: it gives the same length for every pose, to the
last bit (moment arms are central differences of these lengths, so bits matter)."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from gaitflow.errors import ModelError
from gaitflow.muscles import wrapping as W
from gaitflow.muscles.batch import BatchPoses, path_lengths
from gaitflow.muscles.paths import MusclePath, PathPoint, PathWrap, path_length, read_muscle_paths, read_wrap_objects

from .test_paths import MODELS, N_STATES


@pytest.fixture(scope="module")
def opensim_states(opensim_ref) -> dict[str, list[dict]]:
    return {k: opensim_ref("path_states", model=str(MODELS[k]), n=N_STATES[k], seed=3) for k in MODELS}


def _batch(states: list[dict]) -> BatchPoses:
    bodies = list(states[0]["poses"])
    rot = {b: np.array([st["poses"][b][0] for st in states], dtype=float) for b in bodies}
    pos = {b: np.array([st["poses"][b][1] for st in states], dtype=float) for b in bodies}
    values = {c: np.array([st["q"][c] for st in states], dtype=float) for c in states[0]["q"]}
    return BatchPoses(rot, pos, values)


@pytest.mark.parametrize("key", list(MODELS))
def test_batched_lengths_match_opensim_and_scalar(key: str, opensim_states: dict[str, list[dict]]) -> None:
    states = opensim_states[key]
    paths, wraps = read_muscle_paths(MODELS[key]), read_wrap_objects(MODELS[key])
    poses = _batch(states)
    worst_ref = worst_scalar = 0.0
    for muscle, path in paths.items():
        lengths = path_lengths(path, wraps, poses)
        ref = np.array([st["lengths"][muscle] for st in states])
        scalar = np.array([path_length(path, wraps, {b: (np.array(r), np.array(p))
                                                        for b, (r, p) in st["poses"].items()}.__getitem__, st["q"])
                           for st in states])
        worst_ref = max(worst_ref, float(np.abs(lengths - ref).max()))
        worst_scalar = max(worst_scalar, float(np.abs(lengths - scalar).max()))
    assert worst_ref < 1e-9 and worst_scalar == 0.0, (worst_ref, worst_scalar)
    # rows: any subset, in any order, gives the same values
    rows = np.arange(poses.n)[::-2]
    for muscle in list(paths)[:5]:
        np.testing.assert_array_equal(path_lengths(paths[muscle], wraps, poses, rows=rows),
                                      path_lengths(paths[muscle], wraps, poses)[rows])


def _two_body_path(wrap_names: tuple[str, ...]) -> MusclePath:
    points = [PathPoint("p1", "a", np.zeros(3)), PathPoint("p2", "b", np.zeros(3))]
    return MusclePath("m", points, [PathWrap(w) for w in wrap_names])


@pytest.mark.parametrize("quadrant", ["all", "+x", "-x", "+y", "-y"])
@pytest.mark.parametrize("second_wrap", [False, True], ids=["one wrap", "two wraps"])
@pytest.mark.parametrize("kind", ["cylinder", "short cylinder", "sphere"])
def test_batched_random_wraps_match_scalar(quadrant: str, second_wrap: bool, kind: str) -> None:
    """Random segments over a cylinder (long, short) or a sphere (scalar fallback), one or two
    PathWraps (the second a cylinder close by, so both wrap and OpenSim's pass loop runs)."""
    rng = np.random.default_rng(zlib.crc32(f"{quadrant} {second_wrap} {kind}".encode()))
    n = 40 if second_wrap else 150  # two-wrap paths iterate (slow in the scalar reference)
    if kind == "sphere":
        obj = W.WrapSphere("w", "ground", W.body_fixed_xyz(rng.uniform(-1, 1, 3)), rng.uniform(-0.02, 0.02, 3),
                           radius=0.05, quadrant=quadrant)
    else:
        obj = W.WrapCylinder("w", "ground", W.body_fixed_xyz(rng.uniform(-1, 1, 3)), rng.uniform(-0.02, 0.02, 3),
                             radius=0.05, length=0.08 if kind.startswith("short") else 0.5, quadrant=quadrant)
    other = W.WrapCylinder("v", "ground", W.body_fixed_xyz(rng.uniform(-1, 1, 3)), np.array([0.03, 0.0, 0.0]),
                           radius=0.03, length=0.5, quadrant="all")
    wraps = {"w": obj, "v": other}
    path = _two_body_path(("w", "v") if second_wrap else ("w",))
    p1 = rng.uniform(-0.15, 0.15, (n, 3))
    p2 = rng.uniform(-0.15, 0.15, (n, 3))
    rot = {b: np.repeat(np.eye(3)[None], n, axis=0) for b in "ab"}
    poses = BatchPoses(rot, {"a": p1, "b": p2}, {})
    lengths = path_lengths(path, wraps, poses)
    scalar = np.array([path_length(path, wraps, {"a": (np.eye(3), p1[k]), "b": (np.eye(3), p2[k])}.__getitem__, {})
                       for k in range(n)])
    straight = np.linalg.norm(p1 - p2, axis=1)
    assert (np.abs(scalar - straight) > 1e-9).sum() > n // 10  # many segments wrap
    np.testing.assert_array_equal(lengths, scalar)


def test_unimplemented_surface_is_still_an_error() -> None:
    obj = W.WrapEllipsoid("w", "ground", np.eye(3), np.zeros(3))
    poses = BatchPoses({b: np.eye(3)[None] for b in "ab"},
                       {"a": np.array([[0.1, 0.0, 0.0]]), "b": np.array([[-0.1, 0.0, 0.0]])}, {})
    with pytest.raises(ModelError, match="not implemented"):
        path_lengths(_two_body_path(("w",)), {"w": obj}, poses)
