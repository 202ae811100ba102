"""RestPose validation, lookups and the edit-bone builders."""

from __future__ import annotations

import numpy as np
import pytest
from space_time_sketch.stc_core.errors import MatchError
from space_time_sketch.stc_core.matching.rig import (
    INHERIT_SCALE_MODES,
    RestPose,
    make_chain_rest_pose,
    rest_pose_from_bones,
    vec_roll_to_mat3,
)

RNG = np.random.default_rng(20150801)


def _fields(rp: RestPose) -> dict[str, object]:
    return {
        "names": rp.names,
        "parents": rp.parents.copy(),
        "heads": rp.heads.copy(),
        "tails": rp.tails.copy(),
        "matrices": rp.matrices.copy(),
        "connected": rp.connected.copy(),
        "inherit_scale": rp.inherit_scale,
        "inherit_rotation": rp.inherit_rotation.copy(),
        "world": rp.world.copy(),
    }


def _base() -> RestPose:
    return make_chain_rest_pose([[0, 0, 0], [0, 0, 1], [0, 1, 1], [1, 1, 1]])


def _set(field: str, index: tuple[int, ...], value: float) -> dict[str, object]:
    f = _fields(_base())
    arr = f[field]
    assert isinstance(arr, np.ndarray)
    arr[index] = value
    return f


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"names": ("a", "b", "a")}, "'a': name used twice"),
        ({"parents": np.array([-1, 2, 1])}, "'bone.001': parent index 2 comes after its child"),
        ({"parents": np.array([-1, 0, 7])}, "'bone.002': parent index 7 is not a bone"),
        ({"parents": np.array([-1, 0])}, "parents: expected 3 values"),
        ({"heads": np.zeros((3, 2))}, "heads: expected shape"),
        ({"inherit_scale": ("FULL", "FULL", "SOME")}, "'bone.002': unknown inherit_scale 'SOME'"),
        ({"connected": np.array([True, True, True])}, "'bone.000': connected but has no parent"),
        ({"world": np.zeros((4, 4))}, "world matrix is singular"),
        ({"inherit_scale": ("FULL",)}, "inherit_scale: expected 3 values"),
    ],
)
def test_invalid_fields_are_rejected_with_the_bone_named(
    change: dict[str, object], message: str
) -> None:
    f = _fields(_base())
    f.update(change)
    with pytest.raises(MatchError, match=message.replace("(", r"\(")):
        RestPose(**f)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "index", "value", "message"),
    [
        ("heads", (1, 0), np.nan, "'bone.001': head not finite"),
        ("tails", (2, 2), np.inf, "'bone.002': tail not finite"),
        ("matrices", (0, 0, 3), 0.5, "'bone.000': matrix_local translation is not the head"),
        ("matrices", (1, 0, 0), 2.0, "'bone.001': matrix_local rotation is not orthonormal"),
        ("matrices", (2, 3, 0), 1.0, "'bone.002': matrix_local is not affine"),
        ("tails", (1, 0), 5.0, "'bone.001': matrix_local Y axis does not point"),
        ("world", (0, 0), np.nan, "world matrix not finite"),
    ],
)
def test_inconsistent_values_are_rejected(
    field: str, index: tuple[int, ...], value: float, message: str
) -> None:
    with pytest.raises(MatchError, match=message):
        RestPose(**_set(field, index, value))  # type: ignore[arg-type]


def test_index_names_unknown_bone() -> None:
    rp = _base()
    assert rp.index("bone.002") == 2
    with pytest.raises(MatchError, match="no bone 'spine'"):
        rp.index("spine")


def test_lengths_children_ancestors() -> None:
    rp = _base()
    np.testing.assert_allclose(rp.lengths, [1.0, 1.0, 1.0], atol=1e-12)
    assert rp.children == ((1,), (2,), ())
    assert rp.ancestors(2) == (2, 1, 0)
    assert len(rp) == rp.n_bones == 3


def test_arrays_are_read_only() -> None:
    rp = _base()
    with pytest.raises(ValueError, match="read-only"):
        rp.heads[0, 0] = 1.0


@pytest.mark.parametrize("mode", INHERIT_SCALE_MODES)
def test_every_inherit_scale_mode_is_accepted(mode: str) -> None:
    rp = make_chain_rest_pose([[0, 0, 0], [0, 1, 0], [0, 2, 0]], inherit_scale=mode)
    assert rp.inherit_scale == (mode, mode)


def _directions() -> list[np.ndarray]:
    fixed = [
        np.array(v, dtype=float)
        for v in ([0, 1, 0], [0, -1, 0], [1, 0, 0], [0, 0, 1], [0, -1, 1e-5], [1e-7, -1, 0])
    ]
    return fixed + [RNG.normal(size=3) for _ in range(20)]


@pytest.mark.parametrize("direction", _directions())
def test_vec_roll_to_mat3_is_a_rotation_with_y_along_the_bone(direction: np.ndarray) -> None:
    for roll in (0.0, 0.7, -2.0):
        m = vec_roll_to_mat3(direction, roll)
        np.testing.assert_allclose(m.T @ m, np.eye(3), atol=1e-6)
        assert np.linalg.det(m) == pytest.approx(1.0, abs=1e-6)
        # Blender snaps directions within ~2.5e-4 of -Y onto -Y (its singular branch).
        np.testing.assert_allclose(m[:, 1], direction / np.linalg.norm(direction), atol=2.5e-4)


def test_roll_turns_x_about_the_bone_axis() -> None:
    d = np.array([0.3, 0.5, -0.8])
    m0 = vec_roll_to_mat3(d, 0.0)
    m1 = vec_roll_to_mat3(d, 0.9)
    cos = float(m0[:, 0] @ m1[:, 0])
    sin = float(np.cross(m0[:, 0], m1[:, 0]) @ m0[:, 1])
    assert np.arctan2(sin, cos) == pytest.approx(0.9, abs=1e-9)


def test_y_up_bone_has_identity_rest_matrix() -> None:
    np.testing.assert_allclose(vec_roll_to_mat3([0, 2, 0], 0.0), np.eye(3), atol=1e-12)


def test_offsets_compose_back_to_the_rest_matrices() -> None:
    heads = RNG.normal(size=(5, 3))
    tails = heads + RNG.normal(size=(5, 3))
    rp = rest_pose_from_bones(
        [f"b{i}" for i in range(5)], [-1, 0, 1, 1, 0], heads, tails, rolls=RNG.normal(size=5)
    )
    for i in range(5):
        p = rp.parents[i]
        composed = rp.offsets[i] if p < 0 else rp.matrices[p] @ rp.offsets[i]
        np.testing.assert_allclose(composed, rp.matrices[i], atol=1e-12)


def test_chain_builder_connects_and_names() -> None:
    rp = RestPose.chain([[0, 0, 0], [1, 0, 0], [1, 2, 0]], prefix="spine")
    assert rp.names == ("spine.000", "spine.001")
    assert rp.connected.tolist() == [False, True]
    np.testing.assert_allclose(rp.lengths, [1.0, 2.0])
    with pytest.raises(MatchError, match="joints must be"):
        make_chain_rest_pose([[0, 0, 0]])
