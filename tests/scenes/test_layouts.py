"""Tests for the ``pile`` and ``packed`` scenes (VGN/GIGA-style layouts) and the layout registry."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
import pytest

from scenes.camera import Camera
from scenes.objects import generate_object, stable_orientation
from scenes.scene import (
    CAMERA_NAME,
    FLOOR_Z,
    IMAGE_SIZE,
    LAYOUTS,
    PILE_WALLS_BODY,
    PILE_WALLS_PARK_POS,
    SCENES,
    WORKSPACE_CENTER,
    build_scene,
    scene_layout,
)


def _positions(scene) -> np.ndarray:
    return np.array([scene.object_pose(o)[0] for o in scene.objects])


def _mean_pairwise_xy_distance(scene) -> float:
    p = _positions(scene)[:, :2]
    return float(np.mean([np.linalg.norm(a - b) for a, b in itertools.combinations(p, 2)]))


def _footprint(scene, obj) -> tuple[np.ndarray, np.ndarray]:
    """World-frame axis-aligned xy footprint (lo (2,), hi (2,)) [m] of a placed object."""
    p, R = scene.object_pose(obj)
    e = np.eye(3)[:2]
    lo = np.array([p[k] - obj.spec.support(R.T @ -e[k]) for k in range(2)])
    hi = np.array([p[k] + obj.spec.support(R.T @ e[k]) for k in range(2)])
    return lo, hi


def _gap(a, b) -> float:
    """Distance [m] between two axis-aligned footprints (negative: they overlap)."""
    (lo1, hi1), (lo2, hi2) = a, b
    return float(np.max(np.maximum(lo2 - hi1, lo1 - hi2)))


def _assert_settled_in_view(scene) -> None:
    m, d = scene.model, scene.data
    assert all(scene.on_table(o) for o in scene.objects)
    before = _positions(scene)
    mujoco.mj_step(m, d, nstep=int(0.5 / m.opt.timestep))
    assert np.abs(_positions(scene) - before).max() < 0.002  # [m] in 0.5 s
    for o in scene.objects:
        dof = m.jnt_dofadr[m.body_jntadr[o.body_id]]
        assert np.linalg.norm(d.qvel[dof : dof + 3]) < 0.01  # [m/s]
    cam = Camera(m, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    seg = cam.render_segmentation(d)
    cam.close()
    for o in scene.objects:
        assert (seg == o.body_id).sum() > 20, f"{o.body_name} not visible to the overhead camera"


def test_registry_entries_have_the_keys_and_a_valid_layout():
    for name, entry in SCENES.items():
        assert {"objects", "pile", "doc", "layout"} <= set(entry), name
        assert scene_layout(name) in LAYOUTS
    assert SCENES["pile"]["objects"] == SCENES["packed"]["objects"] == 5
    assert (scene_layout("single"), scene_layout("clutter")) == ("spread", "column")


def test_entries_without_layout_fall_back_to_the_pile_flag(monkeypatch):
    monkeypatch.setitem(SCENES, "legacy_pile", {"objects": 2, "pile": True, "doc": ""})
    monkeypatch.setitem(SCENES, "legacy_spread", {"objects": 1, "pile": False, "doc": ""})
    assert scene_layout("legacy_pile") == "column" and scene_layout("legacy_spread") == "spread"


@pytest.mark.parametrize("name", ["pile", "packed"])
def test_new_scenes_settle_on_the_table_in_view(name):
    scene = build_scene(name, rng=0)
    assert len(scene.objects) == 5
    _assert_settled_in_view(scene)


def test_pile_is_denser_than_clutter():
    seeds = range(4)
    pile = np.mean([_mean_pairwise_xy_distance(build_scene("pile", rng=s)) for s in seeds])
    clutter = np.mean([_mean_pairwise_xy_distance(build_scene("clutter", rng=s)) for s in seeds])
    assert pile < 0.85 * clutter, (pile, clutter)


def test_pile_walls_are_gone_after_building():
    scene = build_scene("pile", rng=1, n_objects=4)
    m, d = scene.model, scene.data
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, PILE_WALLS_BODY)
    assert body >= 0 and m.body_mocapid[body] >= 0
    walls = set(np.flatnonzero(m.geom_bodyid == body))
    assert len(walls) == 4
    np.testing.assert_allclose(d.mocap_pos[m.body_mocapid[body]], PILE_WALLS_PARK_POS)
    np.testing.assert_allclose(m.body_pos[body], PILE_WALLS_PARK_POS)  # a reset keeps them away too
    assert all(d.geom_xpos[g][2] + m.geom_size[g][2] < FLOOR_Z for g in walls)  # under the floor
    assert all(m.geom_contype[g] == 0 for g in walls)  # never touch the arm
    for _ in range(int(0.3 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        assert not any(c.geom1 in walls or c.geom2 in walls for c in d.contact[: d.ncon])
    cam = Camera(m, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    seg = cam.render_segmentation(d)
    cam.close()
    assert not (seg == body).any()


def test_packed_objects_stand_upright_close_together():
    for seed in (0, 1):
        scene = build_scene("packed", rng=seed)
        feet = [_footprint(scene, o) for o in scene.objects]
        for o, foot in zip(scene.objects, feet, strict=True):
            assert o.spec.shape != "mesh"
            _, R = scene.object_pose(o)
            assert R[2, 2] > 0.995, f"{o.body_name} ({o.spec.shape}) tilted"
            nearest = min(_gap(foot, other) for other in feet if other is not foot)
            assert 0.005 < nearest < 0.035, (o.body_name, nearest)
            assert np.all(np.abs((foot[0] + foot[1]) / 2 - WORKSPACE_CENTER) < 0.15)
        ids = {o.body_id for o in scene.objects}
        d = scene.data
        assert not any(scene.model.geom_bodyid[c.geom1] in ids and scene.model.geom_bodyid[c.geom2] in ids
                       for c in d.contact[: d.ncon])


@pytest.mark.parametrize("name, n", [("pile", 1), ("pile", 8), ("packed", 1), ("packed", 10),
                                     ("single", 3), ("clutter", 1)])
def test_object_count_is_honoured(name, n):
    scene = build_scene(name, rng=2, n_objects=n)
    assert len(scene.objects) == n
    assert all(scene.on_table(o) for o in scene.objects)


@pytest.mark.parametrize("name", ["pile", "packed"])
def test_same_seed_gives_identical_scene(name):
    a = build_scene(name, rng=5, n_objects=3)
    b = build_scene(name, rng=np.random.default_rng(5), n_objects=3)
    c = build_scene(name, rng=6, n_objects=3)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
    assert not np.array_equal(a.data.qpos, c.data.qpos)


def test_stable_orientation_is_identity_for_generated_objects():
    obj = generate_object(np.random.default_rng(0), "capsule")
    np.testing.assert_array_equal(stable_orientation(obj), [1.0, 0.0, 0.0, 0.0])


def _write_tilted_slab_obj(path, angle_rad: float) -> None:
    """A 60 x 40 x 16 mm box, turned by ``angle_rad`` about (1, 1, 0) so that it does not lie flat."""
    corners = np.array([[x, y, z] for x in (-0.03, 0.03) for y in (-0.02, 0.02) for z in (-0.008, 0.008)])
    axis = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    q = np.array([np.cos(angle_rad / 2), *(np.sin(angle_rad / 2) * axis)])
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    v = corners @ R.reshape(3, 3).T
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    lines = [f"v {a:.6f} {b:.6f} {c:.6f}" for a, b, c in v] + [f"f {i + 1} {j + 1} {k + 1}" for i, j, k in faces]
    path.write_text("\n".join(lines) + "\n")


def test_packed_mesh_objects_rest_on_their_stable_face(tmp_path):
    for k, angle in enumerate((0.7, 1.9)):
        _write_tilted_slab_obj(tmp_path / f"slab{k}.obj", angle)
    scene = build_scene("packed", rng=0, n_objects=3, objects_dir=tmp_path)
    _assert_settled_in_view(scene)
    for o in scene.objects:
        assert o.spec.shape == "mesh"
        assert o.spec.height(scene.data.xquat[o.body_id]) == pytest.approx(0.016, abs=1e-3)
        assert o.spec.height(stable_orientation(o.spec)) == pytest.approx(0.016, abs=1e-5)  # file has 1 um precision
