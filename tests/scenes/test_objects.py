"""Tests for scenes.objects: determinism, drop-and-settle physics, surface points, mesh loading."""

from __future__ import annotations

import struct

import mujoco
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from scenes.errors import SceneError
from scenes.meshes import min_horizontal_width
from scenes.objects import (
    SHAPES,
    GeomPart,
    ObjectSpec,
    add_object,
    generate_object,
    load_mesh_objects,
)

SEEDS = (0, 1, 2, 3)


def _quat_mat(q: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=np.float64))
    return m.reshape(3, 3)


def _drop_and_settle(obj: ObjectSpec, seconds: float = 1.0, quat=(1.0, 0.0, 0.0, 0.0)):
    """Drop ``obj`` 2 mm above a plane at z = 0, simulate; return (model, data, qpos of the free joint)."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    add_object(spec, obj, "obj0", pos=(0.5, 0.0, obj.resting_bottom_offset(quat) + 0.002), quat_wxyz=quat)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=int(seconds / model.opt.timestep))
    return model, data, data.joint("obj0_joint").qpos.copy()


def test_shapes_are_listed_and_unknown_shape_lists_them():
    assert len(SHAPES) == 10 and "mug" in SHAPES and "convex" in SHAPES
    with pytest.raises(SceneError, match="valid: box, cylinder"):
        generate_object(np.random.default_rng(0), "banana")


@pytest.mark.parametrize("shape", SHAPES)
def test_same_seed_same_object(shape):
    a = generate_object(np.random.default_rng(7), shape, name="x")
    b = generate_object(np.random.default_rng(7), shape, name="x")
    c = generate_object(np.random.default_rng(8), shape, name="x")
    assert a == b and a != c
    np.testing.assert_array_equal(a.points_local, b.points_local)
    assert a.shape == shape and a.name == "x"
    assert 0.03 <= a.mass_kg <= 0.3
    assert min(a.rgba[:3]) >= 0 and max(a.rgba[:3]) >= 0.6 and a.rgba[3] == 1.0
    assert 100 <= len(a.points_local) <= 1000 and a.points_local.shape[1] == 3


def test_random_shape_draws_several_shapes():
    rng = np.random.default_rng(0)
    assert len({generate_object(rng).shape for _ in range(40)}) >= 6


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("seed", SEEDS)
def test_object_rests_on_table_and_fits_gripper(shape, seed):
    obj = generate_object(np.random.default_rng(seed), shape)
    model, data, qpos = _drop_and_settle(obj)
    assert all(w.number == 0 for w in data.warning), "MuJoCo warnings"
    assert np.linalg.norm(data.joint("obj0_joint").qvel[:3]) < 0.01  # at rest [m/s]
    assert np.linalg.norm(data.joint("obj0_joint").qvel[3:]) < 0.1  # [rad/s]
    world = obj.points_local @ _quat_mat(qpos[3:]).T + qpos[:3]
    assert world[:, 2].min() > -0.003  # no sinking through the table
    assert 0.02 <= world[:, 2].max() <= 0.10
    assert min_horizontal_width(world) <= 0.070
    assert np.linalg.norm(qpos[:2] - (0.5, 0.0)) < 0.01  # did not roll away
    assert abs(model.body("obj0").mass[0] - obj.mass_kg) < 1e-9


@pytest.mark.parametrize("shape", SHAPES)
def test_fits_gripper_in_any_resting_pose(shape):
    """Dropped in a random orientation, the object tumbles to some rest pose that still fits the gripper."""
    for seed in (10, 11):
        rng = np.random.default_rng(seed)
        obj = generate_object(rng, shape)
        q = rng.normal(size=4)
        _, data, qpos = _drop_and_settle(obj, seconds=5.0, quat=q / np.linalg.norm(q))
        assert all(w.number == 0 for w in data.warning)
        assert np.linalg.norm(data.joint("obj0_joint").qvel) < 0.05  # even ellipsoids stop rocking
        world = obj.points_local @ _quat_mat(qpos[3:]).T + qpos[:3]
        assert 0.02 <= world[:, 2].max() <= 0.10 and min_horizontal_width(world) <= 0.070


def test_drop_height_touches_without_penetration():
    for shape in SHAPES:
        obj = generate_object(np.random.default_rng(3), shape)
        q = np.array([0.9, 0.3, -0.2, 0.25]) / np.linalg.norm([0.9, 0.3, -0.2, 0.25])
        z = obj.resting_bottom_offset(q)
        world = obj.points_local @ _quat_mat(q).T
        assert world[:, 2].min() >= -z - 1e-9  # nothing below the table
        assert world[:, 2].min() <= -z + 0.004  # and it touches (up to sampling)
        assert np.linalg.norm(obj.points_local, axis=1).max() <= obj.bounding_radius + 1e-9


def test_box_and_sphere_points_on_surface():
    box = generate_object(np.random.default_rng(1), "box")
    (part,) = box.geoms
    p = np.abs(box.points_local - part.pos) @ np.eye(3)
    half = np.asarray(part.size)
    assert np.all(p <= half + 1e-9)
    assert np.all(np.min(np.abs(p - half), axis=1) < 1e-9)  # on some face
    sphere = generate_object(np.random.default_rng(1), "sphere")
    r = np.linalg.norm(sphere.points_local - sphere.geoms[0].pos, axis=1)
    np.testing.assert_allclose(r, sphere.geoms[0].size[0], atol=1e-9)


def _sdf(part: GeomPart, p: np.ndarray) -> np.ndarray:
    """Signed distance to a primitive part (negative inside); reference implementation for the tests."""
    q = (p - np.asarray(part.pos)) @ _quat_mat(np.asarray(part.quat))
    s = np.asarray(part.size)
    if part.type == "box":
        d = np.abs(q) - s
        return np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(axis=1), 0)
    if part.type == "cylinder":
        d = np.stack([np.hypot(q[:, 0], q[:, 1]) - s[0], np.abs(q[:, 2]) - s[1]], axis=1)
        return np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(axis=1), 0)
    if part.type == "capsule":
        q[:, 2] -= np.clip(q[:, 2], -s[1], s[1])
        return np.linalg.norm(q, axis=1) - s[0]
    if part.type == "sphere":
        return np.linalg.norm(q, axis=1) - s[0]
    k = np.linalg.norm(q / s, axis=1)  # ellipsoid: exact on the surface
    return (k - 1) * s.min()


@pytest.mark.parametrize("shape", [s for s in SHAPES if s != "convex"])
def test_points_lie_on_outer_surface(shape):
    obj = generate_object(np.random.default_rng(5), shape)
    d = np.stack([_sdf(g, obj.points_local) for g in obj.geoms])
    union = d.min(axis=0)  # signed distance to the union of the parts
    assert np.all(np.abs(union) < 1e-3)


def test_convex_points_on_hull_and_stable():
    obj = generate_object(np.random.default_rng(4), "convex")
    (part,) = obj.geoms
    eq = ConvexHull(part.vertices).equations
    dist = obj.points_local @ eq[:, :3].T + eq[:, 3]
    assert np.all(dist.max(axis=1) > -1e-6) and np.all(dist.max(axis=1) < 1e-6)
    assert min_horizontal_width(part.vertices) <= 0.065


def test_add_object_names_and_contact_parameters():
    spec = mujoco.MjSpec()
    mug = generate_object(np.random.default_rng(0), "mug")
    hull = generate_object(np.random.default_rng(0), "convex")
    add_object(spec, mug, "obj0", (0.5, 0, 0.1))
    add_object(spec, hull, "obj1", (0.5, 0.1, 0.1), (0, 0, 0, 1))
    with pytest.raises(SceneError, match="already exists"):
        add_object(spec, mug, "obj0", (0, 0, 0))
    model = spec.compile()
    assert model.njnt == 2 and model.joint("obj1_joint").type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert model.mesh("obj1_mesh0") is not None
    g = model.geom("obj0_geom0")
    assert g.condim[0] == 4
    np.testing.assert_allclose(g.friction, [1.0, 0.005, 0.0001])
    np.testing.assert_allclose(g.rgba, mug.rgba, rtol=1e-6)
    # The compiled mesh sits where the spec's vertices say (MuJoCo re-centres meshes internally).
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    gid = model.geom("obj1_geom0").id
    vadr, vnum = model.mesh_vertadr[model.geom_dataid[gid]], model.mesh_vertnum[model.geom_dataid[gid]]
    world = model.mesh_vert[vadr:vadr + vnum] @ data.geom_xmat[gid].reshape(3, 3).T + data.geom_xpos[gid]
    expected = hull.geoms[0].vertices @ _quat_mat(np.array([0, 0, 0, 1.0])).T + (0.5, 0.1, 0.1)
    assert np.abs(np.sort(world, axis=0) - np.sort(expected, axis=0)).max() < 1e-5


# --- mesh files ------------------------------------------------------------------------------------------

_CUBE_V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
_CUBE_QUADS = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]


def _cube_triangles() -> np.ndarray:
    return np.array([[_CUBE_V[q[0]], _CUBE_V[q[k]], _CUBE_V[q[k + 1]]] for q in _CUBE_QUADS for k in (1, 2)])


def _write_obj(path):
    lines = ["# cube", "mtllib x.mtl", "vt 0 0", "vn 0 0 1"] + [f"v {x} {y} {z}" for x, y, z in _CUBE_V]
    lines += ["f " + " ".join(f"{i + 1}/1/1" for i in q) for q in _CUBE_QUADS[:3]]
    lines += ["f " + " ".join(f"{i - 8}//1" for i in q) for q in _CUBE_QUADS[3:]]  # negative indices
    path.write_text("\n".join(lines) + "\n")


def _write_stl_binary(path, tris):
    body = b"".join(struct.pack("<12fH", 0, 0, 0, *t.ravel(), 0) for t in tris)
    path.write_bytes(b"solid binary header that lies".ljust(80) + struct.pack("<I", len(tris)) + body)


def _write_stl_ascii(path, tris):
    out = ["solid cube"]
    for t in tris:
        out += ["  facet normal 0 0 0", "    outer loop"] + [f"      vertex {x} {y} {z}" for x, y, z in t]
        out += ["    endloop", "  endfacet"]
    path.write_text("\n".join(out + ["endsolid cube"]) + "\n")


def test_load_mesh_objects_obj_and_stl(tmp_path):
    _write_obj(tmp_path / "a_cube.obj")
    _write_stl_binary(tmp_path / "b_bin.stl", _cube_triangles())
    _write_stl_ascii(tmp_path / "c_ascii.STL", _cube_triangles())
    (tmp_path / "notes.txt").write_text("ignored")
    objs = load_mesh_objects(tmp_path, scale=0.04)
    assert [o.name for o in objs] == ["a_cube", "b_bin", "c_ascii"]
    for o in objs:
        (part,) = o.geoms
        assert o.shape == "mesh" and part.vertices.shape == (8, 3) and part.faces.shape == (12, 3)
        np.testing.assert_allclose(part.vertices.mean(axis=0), 0, atol=1e-9)  # re-centred
        np.testing.assert_allclose(np.ptp(part.vertices, axis=0), 0.04, rtol=1e-6)
        assert o.resting_bottom_offset() == pytest.approx(0.02)
        assert 0.03 <= o.mass_kg <= 0.3
    _, data, qpos = _drop_and_settle(objs[1])
    assert all(w.number == 0 for w in data.warning)
    assert qpos[2] == pytest.approx(0.02, abs=2e-3)
    again = load_mesh_objects(tmp_path, scale=0.04)
    assert [o.rgba for o in again] == [o.rgba for o in objs]


def test_load_mesh_objects_errors(tmp_path):
    with pytest.raises(SceneError, match="does not exist"):
        load_mesh_objects(tmp_path / "missing")
    with pytest.raises(SceneError, match=r"\.obj, \.stl"):
        load_mesh_objects(tmp_path)
    _write_obj(tmp_path / "cube.obj")
    for bad in (0, -1.0, float("nan")):
        with pytest.raises(SceneError, match="scale"):
            load_mesh_objects(tmp_path, scale=bad)
    with pytest.raises(SceneError, match="too wide"):
        load_mesh_objects(tmp_path, scale=1.0)
    (tmp_path / "broken.stl").write_bytes(b"\x00\x01garbage")
    with pytest.raises(SceneError, match="broken.stl"):
        load_mesh_objects(tmp_path, scale=0.04)
    (tmp_path / "broken.stl").unlink()
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 zero\n")
    with pytest.raises(SceneError, match=r"bad.obj, line 2"):
        load_mesh_objects(tmp_path, scale=0.04)
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
    with pytest.raises(SceneError, match="flat or degenerate"):
        load_mesh_objects(tmp_path, scale=0.04)


def test_dense_mesh_keeps_a_few_hundred_points(tmp_path):
    u = np.random.default_rng(0).normal(size=(3000, 3))
    sphere = u / np.linalg.norm(u, axis=1, keepdims=True) * 0.03
    _write_stl_binary(tmp_path / "ball.stl", sphere[ConvexHull(sphere).simplices])
    (obj,) = load_mesh_objects(tmp_path)
    assert 100 <= len(obj.points_local) <= 1000
    np.testing.assert_allclose(np.linalg.norm(obj.points_local, axis=1), 0.03, atol=1e-3)


def test_families_resolve_names_and_groups_in_a_fixed_order():
    from scenes.objects import FAMILIES, HELD_OUT_FAMILIES, HOUSEHOLD, RANDOM, resolve_families

    assert resolve_families(None) == SHAPES
    named = tuple(f for f in FAMILIES if f not in RANDOM)  # "all": every named family (random ones opt in)
    assert resolve_families("all") == named == (*SHAPES, *HOUSEHOLD)
    assert resolve_families("seen,random")[-2:] == RANDOM
    assert resolve_families("cup, box,cup") == ("box", "cup")
    assert resolve_families("flat") == ("lid", "card", "coin")
    seen = resolve_families("seen")
    assert not set(seen) & set(HELD_OUT_FAMILIES) and set(seen) | set(HELD_OUT_FAMILIES) == set(named)
    for bad in ("spoon", "", "box,spoon"):
        with pytest.raises(SceneError, match="valid:"):
            resolve_families(bad)


def test_default_families_draw_the_same_objects_as_the_primitive_group():
    for seed in range(5):
        a = generate_object(np.random.default_rng(seed))
        b = generate_object(np.random.default_rng(seed), families="primitive")
        assert a.shape == b.shape and a.geoms == b.geoms and a.shape in SHAPES


def test_a_family_set_draws_only_its_families():
    from scenes.objects import HELD_OUT_FAMILIES

    rng = np.random.default_rng(3)
    shapes = {generate_object(rng, families="held-out").shape for _ in range(25)}
    assert shapes <= set(HELD_OUT_FAMILIES) and len(shapes) >= 3
