"""Tests for scenes.families: valid convex parts, gripper-sized resting poses, determinism, MuJoCo stability."""

from __future__ import annotations

from functools import cache

import mujoco
import numpy as np
import pytest

from scenes.families import GROUPS, HOUSEHOLD_FAMILIES, MAX_PARTS, Family
from scenes.meshes import min_face_width, min_horizontal_width
from scenes.objects import (
    HELD_OUT_FAMILIES,
    HOUSEHOLD,
    HOUSEHOLD_GROUPS,
    RANDOM,
    GeomPart,
    ObjectSpec,
    family_groups,
    generate_object,
)
from scenes.random_shapes import RANDOM_FAMILIES
from tests.scenes.test_objects import _drop_and_settle

SEEDS = tuple(range(12))
SIM_SEEDS = (0, 1, 2, 3)
HOLLOW = ("cup", "bowl", "vase")
NAMES = (*HOUSEHOLD_FAMILIES, *RANDOM_FAMILIES)  # the random training shapes meet the same constraints
REGISTRY = {**HOUSEHOLD_FAMILIES, **RANDOM_FAMILIES}


@cache
def make(family: str, seed: int) -> ObjectSpec:
    """The object of ``family`` that the generator makes from ``default_rng(seed)``."""
    return generate_object(np.random.default_rng(seed), family, name="o")


def _face_planes(part: GeomPart) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward normals (M, 3) and offsets (M,) of a mesh part's faces, in the object frame."""
    v = part.vertices @ part.rotation.T + np.asarray(part.pos)
    tri = v[part.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.einsum("ij,ij->i", n, tri[:, 0])


def _inside(part: GeomPart, p: np.ndarray, margin: float = 1e-5) -> bool:
    """Whether object-frame point ``p`` is strictly inside the part (a mesh as its convex hull)."""
    if part.type != "mesh":
        return bool(part.contains(p[None])[0])
    n, d = _face_planes(part)
    return bool(np.all(n @ p - d < -margin))


def _box_centre(obj: ObjectSpec) -> np.ndarray:
    """Centre [m] of the object-frame bounding box."""
    return np.array([(obj.support(e) - obj.support(-e)) / 2 for e in np.eye(3)])


def _extents(obj: ObjectSpec) -> np.ndarray:
    """Exact sides [m] of the object-frame bounding box, sorted ascending."""
    return np.sort([obj.support(e) + obj.support(-e) for e in np.eye(3)])


def test_registry_lists_the_families_in_order():
    assert tuple(HOUSEHOLD_FAMILIES) == HOUSEHOLD
    for name, fam in HOUSEHOLD_FAMILIES.items():
        assert isinstance(fam, Family) and fam.name == name and name in HOUSEHOLD_GROUPS[fam.group]
        assert fam.group in GROUPS and callable(fam.build)
        lo, hi = fam.height_range
        assert 0.010 <= lo < hi <= 0.096
        assert fam.doc and "\n" not in fam.doc and "mm" in fam.doc


@pytest.mark.parametrize("family", NAMES)
def test_parts_are_closed_convex_and_thick_enough(family):
    for seed in SEEDS:
        parts = make(family, seed).geoms
        assert 1 <= len(parts) <= MAX_PARTS
        for part in parts:
            if part.type != "mesh":
                size = np.asarray(part.size)
                thinnest = 2 * size.min() if part.type in ("box", "ellipsoid", "sphere") else 2 * size[0]
                assert thinnest >= 0.003 and (part.type != "cylinder" or 2 * size[1] >= 0.003)
                continue
            f = part.faces
            edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
            _, counts = np.unique(edges, axis=0, return_counts=True)
            assert np.all(counts == 2), f"{family} seed {seed}: mesh not closed"
            tri = part.vertices[f]
            volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
            assert volume > 0, f"{family} seed {seed}: mesh volume {volume}"
            n, d = _face_planes(part)
            v = part.vertices @ part.rotation.T + np.asarray(part.pos)
            assert (v @ n.T - d).max() <= 1e-7, f"{family} seed {seed}: mesh not convex"
            assert min_face_width(part.vertices) >= 0.003 - 1e-9, f"{family} seed {seed}: part under 3 mm"


@pytest.mark.parametrize("family", NAMES)
def test_resting_pose_fits_height_range_and_gripper(family):
    lo, hi = REGISTRY[family].height_range
    for seed in SEEDS:
        obj = make(family, seed)
        assert lo <= obj.height() <= hi, f"{family} seed {seed}: height {obj.height():.4f}"
        ext = _extents(obj)
        pts = np.vstack([obj.points_local, *(g.vertices @ g.rotation.T + np.asarray(g.pos)
                                             for g in obj.geoms if g.type == "mesh")])
        assert np.all(np.ptp(pts, axis=0) <= ext.max() + 1e-9)
        assert ext[2] <= 0.100 and ext[1] <= 0.066, f"{family} seed {seed}: box {ext}"
        assert min_horizontal_width(obj.points_local) <= 0.066
        assert np.linalg.norm(_box_centre(obj)) < 0.025, f"{family} seed {seed}: origin far from the centre"


@pytest.mark.parametrize("family", NAMES)
def test_same_seed_same_parts_other_seed_other_object(family):
    build = REGISTRY[family].build
    assert build(np.random.default_rng(5)) == build(np.random.default_rng(5))
    objects = [build(np.random.default_rng(s)) for s in SEEDS]
    assert all(a != b for k, a in enumerate(objects) for b in objects[k + 1:])


@pytest.mark.parametrize("family", HOLLOW)
def test_hollow_families_are_empty_on_the_axis(family):
    for seed in SEEDS:
        obj = make(family, seed)
        centre = _box_centre(obj)  # on the axis, at mid-height
        assert not any(_inside(g, centre) for g in obj.geoms), f"{family} seed {seed}: solid at mid-height"


@pytest.mark.parametrize("family", NAMES)
def test_rests_upright_in_mujoco(family):
    for seed in SIM_SEEDS:
        _, data, qpos = _drop_and_settle(make(family, seed))  # dropped 2 mm above a plane at x = 0.5 m
        qvel = data.joint("obj0_joint").qvel
        assert np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, qpos[3:] / np.linalg.norm(qpos[3:]))
        tilt = np.degrees(np.arccos(np.clip(mat[8], -1.0, 1.0)))  # angle of the body z axis from vertical
        assert tilt < 8.0, f"{family} seed {seed}: tilted {tilt:.1f} deg"
        assert np.hypot(qpos[0] - 0.5, qpos[1]) < 0.01, f"{family} seed {seed}: slid {qpos[:2]}"


def test_random_shapes_are_opt_in_training_families_never_held_out():
    assert tuple(RANDOM_FAMILIES) == RANDOM and all(f.group == "random" for f in RANDOM_FAMILIES.values())
    groups = family_groups()
    assert groups["random"] == RANDOM
    assert not set(RANDOM) & (set(groups["seen"]) | set(groups["all"]) | set(HELD_OUT_FAMILIES))
    kinds = {generate_object(np.random.default_rng(s), "composite").height() for s in range(6)}
    assert len(kinds) == 6  # every seed another object
