"""Scene registry and builder: table + arm + overhead RGB-D camera + lights + objects.

A scene is built with ``MjSpec``: the arm's spec from :mod:`robot` is the base, and this module adds the floor,
table, camera, lights and objects to its worldbody, compiles it, puts the arm in its ``home`` keyframe and lets
the objects fall and settle. Everything random comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from scenes.errors import SceneError

TABLE_TOP_Z = 0.0  # [m] world height of the table surface
WORKSPACE_CENTER = (0.5, 0.0)  # [m] (x, y) of the workspace centre on the table
WORKSPACE_SIZE = 0.30  # [m] side of the square workspace
CAMERA_NAME = "overhead"
CAMERA_POS = (0.5, 0.0, 0.70)  # [m]
IMAGE_SIZE = 224  # [px] square images, the network's input size
VIEW_HALF_M = 0.18  # [m] half the side of the square the camera sees on the table
CAMERA_FOVY_DEG = 2.0 * math.degrees(math.atan(VIEW_HALF_M / (CAMERA_POS[2] - TABLE_TOP_Z)))
FLOOR_Z = -0.75  # [m]
PARK_POS = (0.0, 1.2, FLOOR_Z + 0.15)  # [m] where removed objects are parked, out of every view

# Registry: scene name -> default number of objects and the spawn pattern.
SCENES: dict[str, dict] = {
    "single": {"objects": 1, "pile": False, "doc": "one object near the workspace centre"},
    "clutter": {"objects": 5, "pile": True, "doc": "objects dropped into a pile in the 30x30 cm workspace"},
}


@dataclass
class SceneObject:
    """An object placed in a built scene."""

    spec: object  # scenes.objects.ObjectSpec
    body_name: str
    body_id: int = -1
    qpos_adr: int = -1
    removed: bool = False


@dataclass
class Scene:
    """A compiled, settled scene."""

    name: str
    model: object  # mujoco.MjModel
    data: object  # mujoco.MjData
    objects: list[SceneObject] = field(default_factory=list)
    seed: int | None = None

    def object_pose(self, obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation 3x3) of an object's body in the world."""
        return self.data.xpos[obj.body_id].copy(), self.data.xmat[obj.body_id].reshape(3, 3).copy()

    def on_table(self, obj: SceneObject) -> bool:
        """True if the object rests on the table inside the camera's view (not parked, not fallen off)."""
        if obj.removed:
            return False
        p = self.data.xpos[obj.body_id]
        return bool(
            p[2] > TABLE_TOP_Z - 0.02
            and abs(p[0] - WORKSPACE_CENTER[0]) < VIEW_HALF_M
            and abs(p[1] - WORKSPACE_CENTER[1]) < VIEW_HALF_M
        )

    def remaining(self) -> list[SceneObject]:
        return [o for o in self.objects if self.on_table(o)]

    def object_by_body(self, body_id: int) -> SceneObject | None:
        for o in self.objects:
            if o.body_id == body_id:
                return o
        return None

    def park(self, obj: SceneObject) -> None:
        """Take an object out of the scene (after a successful pick): park it far away on the floor."""
        import mujoco

        k = self.objects.index(obj)
        adr = obj.qpos_adr
        self.data.qpos[adr : adr + 3] = (PARK_POS[0] + 0.15 * k, PARK_POS[1], PARK_POS[2])
        self.data.qpos[adr + 3 : adr + 7] = (1.0, 0.0, 0.0, 0.0)
        dof = self.model.jnt_dofadr[self.model.body_jntadr[obj.body_id]]
        self.data.qvel[dof : dof + 6] = 0.0
        obj.removed = True
        mujoco.mj_forward(self.model, self.data)


def scene_names() -> list[str]:
    return sorted(SCENES)


def check_scene_name(name: str) -> str:
    if name not in SCENES:
        raise SceneError(f"unknown scene {name!r}; valid scenes: {', '.join(scene_names())}")
    return name


def add_environment(spec, camera_pos: Sequence[float] = CAMERA_POS, fovy_deg: float = CAMERA_FOVY_DEG) -> None:
    """Add floor, table, overhead camera and lights to ``spec`` (an MjSpec with the arm already in it)."""
    import mujoco

    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, 640)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, 480)
    spec.visual.headlight.ambient = (0.15, 0.15, 0.15)
    spec.visual.headlight.diffuse = (0.25, 0.25, 0.25)
    spec.visual.headlight.specular = (0.0, 0.0, 0.0)
    wb = spec.worldbody
    wb.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=(3, 3, 0.05), pos=(0, 0, FLOOR_Z),
        rgba=(0.35, 0.35, 0.38, 1),
    )
    table = wb.add_body(name="table", pos=(0.45, 0.0, TABLE_TOP_Z - 0.025))
    table.add_geom(
        name="table_top", type=mujoco.mjtGeom.mjGEOM_BOX, size=(0.45, 0.6, 0.025),
        rgba=(0.62, 0.55, 0.45, 1), friction=(1.0, 0.005, 0.0001), condim=4,
    )
    for i, (dx, dy) in enumerate([(-0.4, -0.55), (-0.4, 0.55), (0.4, -0.55), (0.4, 0.55)]):
        table.add_geom(
            name=f"table_leg{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=(0.025, 0.025, 0.35),
            pos=(dx, dy, -0.375), rgba=(0.4, 0.35, 0.3, 1),
        )
    # Optical axis straight down; camera +x = world -y, camera +y (image up) = world +x.
    wb.add_camera(
        name=CAMERA_NAME, pos=tuple(camera_pos), fovy=fovy_deg,
        quat=_quat_from_xyaxes((0.0, -1.0, 0.0), (1.0, 0.0, 0.0)),
    )
    wb.add_light(name="key", pos=(0.5, -0.5, 1.6), dir=(0.0, 0.3, -1.0), diffuse=(0.45, 0.45, 0.45),
                 castshadow=False)
    wb.add_light(name="fill", pos=(0.2, 0.6, 1.4), dir=(0.2, -0.4, -1.0), diffuse=(0.2, 0.2, 0.2),
                 castshadow=False)


def _quat_from_xyaxes(x, y) -> tuple[float, float, float, float]:
    x = np.asarray(x, float) / np.linalg.norm(x)
    y = np.asarray(y, float) / np.linalg.norm(y)
    z = np.cross(x, y)
    R = np.stack([x, y, z], axis=1)
    return _mat_to_quat(R)


def _mat_to_quat(R: np.ndarray) -> tuple[float, float, float, float]:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, dtype=float).reshape(9))
    return tuple(float(v) for v in q)


def _random_quat(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def spawn_poses(rng: np.random.Generator, objects, pile: bool) -> list[tuple[np.ndarray, np.ndarray]]:
    """Drop poses (pos, quat) for ``objects`` above the workspace; a pile stacks them in a tight column."""
    cx, cy = WORKSPACE_CENTER
    poses = []
    z = TABLE_TOP_Z
    for obj in objects:
        r = float(obj.bounding_radius)
        if pile:
            xy = rng.uniform(-0.08, 0.08, size=2)
        else:
            xy = rng.uniform(-0.05, 0.05, size=2)
        z += r + 0.005
        poses.append((np.array([cx + xy[0], cy + xy[1], z]), _random_quat(rng) if pile else _yaw_quat(rng)))
        z += r
    return poses


def _yaw_quat(rng: np.random.Generator) -> np.ndarray:
    a = rng.uniform(-math.pi, math.pi)
    return np.array([math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)])


def build_scene(
    name: str = "single",
    rng: np.random.Generator | int | None = None,
    n_objects: int | None = None,
    objects: Sequence | None = None,
    objects_dir: str | os.PathLike | None = None,
    object_scale: float = 1.0,
    settle_s: float = 4.0,
    max_tries: int = 5,
    base_spec: Callable[[], object] | None = None,
    randomize: Callable[[object, np.random.Generator], None] | None = None,
) -> Scene:
    """Build, compile and settle a registered scene.

    Args:
        name: a registered scene (see :data:`SCENES`).
        rng: Generator or seed; every random choice comes from it.
        n_objects: number of objects (default: the scene's).
        objects: explicit ObjectSpecs to place (overrides generation).
        objects_dir: folder of ``.obj``/``.stl`` meshes used as the object set.
        object_scale: scale applied to user meshes.
        settle_s: simulated time [s] to let the objects fall and come to rest.
        base_spec: returns the MjSpec the scene is added to (default: the arm's, ``robot.load_arm_spec``).
        randomize: called as ``randomize(spec, rng)`` before compiling (domain randomisation).
    """
    import mujoco

    from robot.model import load_arm_spec
    from scenes import objects as objlib

    check_scene_name(name)
    seed = rng if isinstance(rng, int) else None
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    entry = SCENES[name]
    if n_objects is None:
        n_objects = entry["objects"] if objects is None else len(objects)
    if isinstance(n_objects, bool) or not isinstance(n_objects, int | np.integer) or n_objects < 1:
        raise SceneError(f"number of objects must be a positive integer, got {n_objects!r}")
    pool = None
    if objects_dir is not None:
        pool = objlib.load_mesh_objects(objects_dir, scale=object_scale)

    for _attempt in range(max_tries):
        if objects is not None:
            chosen = list(objects)[:n_objects]
        elif pool is not None:
            idx = rng.integers(0, len(pool), size=n_objects)
            chosen = [pool[int(i)] for i in idx]
        else:
            chosen = [objlib.generate_object(rng, name=f"obj{i}") for i in range(n_objects)]
        spec = (base_spec or load_arm_spec)()
        add_environment(spec)
        placed = []
        for i, (obj, (pos, quat)) in enumerate(zip(chosen, spawn_poses(rng, chosen, entry["pile"]), strict=True)):
            objlib.add_object(spec, obj, f"obj{i}", pos, quat)
            placed.append(SceneObject(obj, f"obj{i}"))
        if randomize is not None:
            randomize(spec, rng)
        model = spec.compile()
        data = mujoco.MjData(model)
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
        if key >= 0:
            # The keyframe only covers the arm: set arm qpos/ctrl from it, keep the object poses from the spec.
            nq_arm = _arm_qpos_count(model)
            data.qpos[:nq_arm] = model.key_qpos[key][:nq_arm]
            data.ctrl[:] = model.key_ctrl[key]
        for o in placed:
            o.body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, o.body_name)
            o.qpos_adr = int(model.jnt_qposadr[model.body_jntadr[o.body_id]])
        scene = Scene(name, model, data, placed, seed)
        mujoco.mj_forward(model, data)
        _settle(scene, settle_s)
        if all(scene.on_table(o) for o in placed):
            return scene
    raise SceneError(f"could not settle scene {name!r} with all objects on the table after {max_tries} tries")


def _arm_qpos_count(model) -> int:
    """Number of qpos entries before the first free joint (the arm and gripper come first in the spec)."""
    import mujoco

    for j in range(model.njnt):
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            return int(model.jnt_qposadr[j])
    return model.nq


def _settle(scene: Scene, seconds: float, vel_tol: float = 1e-3) -> None:
    import mujoco

    m, d = scene.model, scene.data
    steps = int(seconds / m.opt.timestep)
    for k in range(steps):
        mujoco.mj_step(m, d)
        if k > 100 and k % 50 == 0 and np.max(np.abs(d.qvel)) < vel_tol:
            break
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
