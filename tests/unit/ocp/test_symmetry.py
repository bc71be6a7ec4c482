"""The left/right symmetry map of the OCPs (gaitflow.ocp.gait.mirror_permutation) on the shipped
2D and 3D models: a round trip is the identity, and it is the physical mirror: the pose given by
the mirrored coordinates puts every body where the sagittal-plane reflection (z -> -z) of its
partner body is. Out-of-plane coordinates without a side (pelvis list/rotation/tz, lumbar
bending/rotation) are negated; sided ones keep their sign (OpenSim defines left axes mirrored)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from gaitflow.model.osim import read_osim
from gaitflow.ocp.gait import mirror_permutation
from gaitflow.signal.mirror import LATERAL_COORDINATES, mirror_name
from tests.models import SHIPPED_MODELS

# gait1018 (a planar 3.0 model) is left out: its legs are not placed symmetrically about z = 0.
MODELS = ["2d", "rajagopal", "armless18", "gait2392", "falisse"]


def _body_positions(model, q: np.ndarray) -> dict[str, np.ndarray]:
    pm = model.pin_model
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, model.q_pin(q))
    return {f.name: data.oMf[i].translation.copy() for i, f in enumerate(pm.frames) if f.type == pin.FrameType.BODY}


@pytest.mark.parametrize("name", MODELS)
def test_symmetry_map_is_the_sagittal_mirror(name: str) -> None:
    model = read_osim(SHIPPED_MODELS[name])
    names = list(model.independent)
    perm, sign = mirror_permutation(names, negate=[c for c in names if c in LATERAL_COORDINATES])
    assert np.array_equal(perm[perm], np.arange(len(names)))  # round trip
    assert np.array_equal(sign * sign[perm], np.ones(len(names)))
    rng = np.random.default_rng(7)
    lo = np.array([max(model.coordinates[c].range[0], -1.0) for c in names])
    hi = np.array([min(model.coordinates[c].range[1], 1.0) for c in names])
    for _ in range(3):
        q = lo + (hi - lo) * rng.random(len(names))
        original, mirrored = _body_positions(model, q), _body_positions(model, sign * q[perm])
        checked = 0
        for body, p in original.items():
            partner = mirror_name(body)
            reflected = p * np.array([1.0, 1.0, -1.0])
            assert mirrored[partner] == pytest.approx(reflected, abs=1e-12), (body, partner)
            checked += 1
        assert checked == len(original)


def test_muscle_names_mirror_on_the_2d_and_3d_models() -> None:
    from gaitflow.muscles.parameters import read_muscle_parameters

    for name in ("2d", "rajagopal"):
        muscles = list(read_muscle_parameters(SHIPPED_MODELS[name])["muscle"])
        perm, _ = mirror_permutation(muscles)
        assert np.array_equal(perm[perm], np.arange(len(muscles)))
        assert all(mirror_name(muscles[i]) == muscles[perm[i]] for i in range(len(muscles)))
