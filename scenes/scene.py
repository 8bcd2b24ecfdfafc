"""Scene registry and builder: table + arm + overhead RGB-D camera + lights + objects.

A scene is built with ``MjSpec``: the arm's spec from :mod:`robot` is the base, and this module adds the floor,
table, camera, lights and objects to its worldbody, compiles it, puts the arm in its ``home`` keyframe and lets
the objects fall and settle. Everything random comes from the ``numpy.random.Generator`` passed in.

Registered scenes (:data:`SCENES`): ``single`` and ``clutter`` (dropped in a column), ``pile`` (dropped into
a box that is then removed: a dense heap) and ``packed`` (standing side by side), the last two as in the
VGN/GIGA evaluations; see :data:`LAYOUTS`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ranet import INPUT_SIZE
from scenes.errors import SceneError

TABLE_TOP_Z = 0.0  # [m] world height of the table surface
WORKSPACE_CENTER = (0.5, 0.0)  # [m] (x, y) of the workspace centre on the table
WORKSPACE_SIZE = 0.30  # [m] side of the square workspace
CAMERA_NAME = "overhead"
CAMERA_POS = (0.5, 0.0, 0.70)  # [m]
IMAGE_SIZE = INPUT_SIZE  # [px] square images, the network's input size
VIEW_HALF_M = 0.18  # [m] half the side of the square the camera sees on the table
CAMERA_FOVY_DEG = 2.0 * math.degrees(math.atan(VIEW_HALF_M / (CAMERA_POS[2] - TABLE_TOP_Z)))
FLOOR_Z = -0.75  # [m]
PARK_POS = (0.0, 1.2, FLOOR_Z + 0.15)  # [m] where removed objects are parked, out of every view

LAYOUTS = ("spread", "column", "box", "packed")
"""How a scene places its objects (the registry's ``layout`` key):

- ``spread``: a column above the workspace centre (xy within +-5 cm), upright with random yaw, dropped.
- ``column``: a column (xy within +-8 cm) in random orientations, dropped: a loose clutter.
- ``box``: dropped in random orientations into a square box of thin walls (:data:`PILE_BOX_INNER_M` inner
  side) centred on the workspace; the box is then removed and the heap settles again (VGN/GIGA "pile").
- ``packed``: standing in their stable resting pose with random yaw, side by side in compact rows around the
  workspace centre, 1-3 cm between the axis-aligned footprints (VGN "packed").
"""

# Registry: scene name -> default number of objects ("objects"), random orientations ("pile"), placement
# ("layout", one of LAYOUTS; entries without it fall back to "column" if "pile" else "spread") and "doc".
SCENES: dict[str, dict] = {
    "single": {"objects": 1, "pile": False, "layout": "spread", "doc": "one object near the workspace centre"},
    "clutter": {"objects": 5, "pile": True, "layout": "column",
                "doc": "objects dropped into a pile in the 30x30 cm workspace"},
    "pile": {"objects": 5, "pile": True, "layout": "box",
             "doc": "a dense heap: objects dropped into an 18 cm box that is then removed (VGN/GIGA pile)"},
    "packed": {"objects": 5, "pile": False, "layout": "packed",
               "doc": "objects standing upright side by side, 1-3 cm apart, in compact rows (VGN packed)"},
}

PILE_BOX_INNER_M = 0.18  # [m] inner side of the square box of the "box" layout (widened for larger objects)
PILE_WALL_THICKNESS_M = 0.02  # [m]
PILE_WALLS_BODY = "pile_walls"  # mocap body holding the four wall geoms pile_wall0..pile_wall3
# Where the removed walls wait [m]: below the floor, so the floor and the table hide them from the overhead
# camera; a mocap body never collides with world geoms, and no object can get below the floor.
PILE_WALLS_PARK_POS = (WORKSPACE_CENTER[0], WORKSPACE_CENTER[1], FLOOR_Z - 1.0)
BIN_BODY = "bin"  # static open box beside the workspace (``build_scene(bin=True)``): where pick puts objects
BIN_CENTER = (0.45, 0.40)  # [m] (x, y) on the table, outside the overhead camera's view (|y| <= 0.18 m)
BIN_INNER_M = 0.20  # [m] inner side of its square floor
BIN_WALL_HEIGHT_M = 0.06  # [m] above its floor
BIN_WALL_M = 0.01  # [m] wall and floor thickness
BIN_STACK_M = 0.10  # [m] an object this far above the rim, over the bin, still counts as in it (a heap)
PACKED_GAP_M = (0.01, 0.03)  # [m] range of the gaps between neighbouring footprints of the "packed" layout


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


    def in_bin(self, obj: SceneObject) -> bool:
        """True if ``obj`` rests in the bin: its centre within the bin's inner square, above the bin's floor and
        at most :data:`BIN_STACK_M` above the rim (objects heap up in it)."""
        x, y, z = self.data.xpos[obj.body_id]
        h = BIN_INNER_M / 2
        return (abs(x - BIN_CENTER[0]) < h and abs(y - BIN_CENTER[1]) < h
                and TABLE_TOP_Z + BIN_WALL_M < z < TABLE_TOP_Z + BIN_WALL_M + BIN_WALL_HEIGHT_M + BIN_STACK_M)


def add_bin(spec) -> None:
    """A static open box (floor and four walls, :data:`BIN_BODY`) standing on the table at :data:`BIN_CENTER`."""
    import mujoco

    body = spec.worldbody.add_body(name=BIN_BODY, pos=(BIN_CENTER[0], BIN_CENTER[1], TABLE_TOP_Z))
    h, t, hw = BIN_INNER_M / 2, BIN_WALL_M, BIN_WALL_HEIGHT_M / 2
    rgba = (0.30, 0.42, 0.58, 1.0)
    body.add_geom(name="bin_floor", type=mujoco.mjtGeom.mjGEOM_BOX, size=(h + t, h + t, t / 2), pos=(0, 0, t / 2),
                  rgba=rgba, condim=4)
    for i, (x, y, sx, sy) in enumerate([(h + t / 2, 0, t / 2, h + t), (-h - t / 2, 0, t / 2, h + t),
                                        (0, h + t / 2, h, t / 2), (0, -h - t / 2, h, t / 2)]):
        body.add_geom(name=f"bin_wall{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=(sx, sy, hw),
                      pos=(x, y, t + hw), rgba=rgba, condim=4)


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
    for name, view in SCENE_VIEWS.items():  # viewpoints for people (videos, Foxglove); never the network's input
        pos, quat = view_camera_pose(*view)
        wb.add_camera(name=name, pos=pos, quat=quat, fovy=VIEW_FOVY_DEG)
    wb.add_light(name="key", pos=(0.5, -0.5, 1.6), dir=(0.0, 0.3, -1.0), diffuse=(0.45, 0.45, 0.45),
                 castshadow=False)
    wb.add_light(name="fill", pos=(0.2, 0.6, 1.4), dir=(0.2, -0.4, -1.0), diffuse=(0.2, 0.2, 0.2),
                 castshadow=False)


SCENE_VIEWS = {
    # a 3/4 view from the front right of the table: the arm, the table and the workspace
    "perspective": (140.0, -28.0, 1.45, (0.32, 0.0, 0.16)),
    # from the side (-y), about level with the table: the gripper's descent and lift seen edge-on
    "side": (90.0, -6.0, 0.95, (0.50, 0.0, 0.10)),
}
"""Cameras of every scene besides the overhead one: name -> (azimuth [deg], elevation [deg], distance [m],
look-at point [m]), with MuJoCo's free-camera conventions (``mjvCamera``)."""
VIEW_FOVY_DEG = 45.0  # MuJoCo's default free-camera field of view


def view_camera_pose(azimuth: float, elevation: float, distance: float, lookat) -> tuple[tuple, tuple]:
    """(pos, quat wxyz) of a fixed camera that sees what a MuJoCo free camera with these parameters sees."""
    az, el = math.radians(azimuth), math.radians(elevation)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    pos = np.asarray(lookat, dtype=float) - distance * forward
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return tuple(float(v) for v in pos), _quat_from_xyaxes(tuple(right), tuple(up))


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


def scene_layout(name: str) -> str:
    """Layout (one of :data:`LAYOUTS`) of registered scene ``name``."""
    entry = SCENES[check_scene_name(name)]
    layout = entry.get("layout", "column" if entry["pile"] else "spread")
    if layout not in LAYOUTS:
        raise SceneError(f"scene {name!r} has unknown layout {layout!r}; valid layouts: {', '.join(LAYOUTS)}")
    return layout


def box_drop_poses(rng: np.random.Generator, objects) -> tuple[list[tuple[np.ndarray, np.ndarray]], float, float]:
    """Drop poses inside the pile box: a column, each object's bounding sphere inside the walls, random
    orientations. Returns ``(poses, inner_half_side [m], column_top_z [m])``."""
    cx, cy = WORKSPACE_CENTER
    half = max(PILE_BOX_INNER_M / 2, max(float(o.bounding_radius) for o in objects) + 0.005)
    poses = []
    z = TABLE_TOP_Z
    for obj in objects:
        r = float(obj.bounding_radius)
        m = max(half - r - 0.002, 0.0)
        xy = rng.uniform(-m, m, size=2)
        z += r + 0.005
        poses.append((np.array([cx + xy[0], cy + xy[1], z]), _random_quat(rng)))
        z += r
    return poses, half, z


def add_pile_walls(spec, inner_half: float, height: float) -> None:
    """Add the pile box: mocap body :data:`PILE_WALLS_BODY` with four thin walls around the workspace centre.

    Its default position is :data:`PILE_WALLS_PARK_POS` (removed); :func:`build_scene` moves it into place
    through ``data.mocap_pos`` for the first settling only. The walls touch objects (contype 1) but not the
    arm (contype 2): contype 0, conaffinity 1.
    """
    import mujoco

    body = spec.worldbody.add_body(name=PILE_WALLS_BODY, pos=PILE_WALLS_PARK_POS, mocap=True)
    t = PILE_WALL_THICKNESS_M / 2
    off = inner_half + t
    for k, (dx, dy, sx, sy) in enumerate([(off, 0, t, off + t), (-off, 0, t, off + t),
                                          (0, off, off + t, t), (0, -off, off + t, t)]):
        body.add_geom(
            name=f"pile_wall{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=(sx, sy, height / 2),
            pos=(dx, dy, height / 2), rgba=(0.8, 0.8, 0.85, 0.3), contype=0, conaffinity=1, condim=3,
            friction=(0.5, 0.005, 0.0001),
        )


def packed_poses(rng: np.random.Generator, objects) -> list[tuple[np.ndarray, np.ndarray]]:
    """Poses for objects standing side by side: stable resting orientation turned by a random yaw, in rows.

    Rows run along world y and follow each other along world x; ``ceil(sqrt(n))`` objects per row. Neighbouring
    axis-aligned footprints (exact extents from the object's support function) are
    :data:`PACKED_GAP_M` apart; the block is centred on the workspace centre; objects start 2 mm above the
    table.
    """
    import mujoco

    from scenes.objects import stable_orientation

    quats, lo, hi = [], [], []  # lo/hi: (x, y) extents [m] of each footprint about the body origin
    ex, ey = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    for obj in objects:
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, _yaw_quat(rng), stable_orientation(obj))
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, q)
        R = R.reshape(3, 3)
        quats.append(q)
        lo.append((-obj.support(R.T @ -ex), -obj.support(R.T @ -ey)))
        hi.append((obj.support(R.T @ ex), obj.support(R.T @ ey)))
    n = len(objects)
    per_row = math.ceil(math.sqrt(n))
    rows = [list(range(i, min(i + per_row, n))) for i in range(0, n, per_row)]
    xy = np.zeros((n, 2))
    x_cursor = 0.0
    for r, row in enumerate(rows):
        if r:
            x_cursor += rng.uniform(*PACKED_GAP_M)
        row_lo = min(lo[k][0] for k in row)
        row_hi = max(hi[k][0] for k in row)
        x_row = x_cursor - row_lo
        y_cursor = 0.0
        for j, k in enumerate(row):
            if j:
                y_cursor += rng.uniform(*PACKED_GAP_M)
            xy[k, 1] = y_cursor - lo[k][1]
            y_cursor = xy[k, 1] + hi[k][1]
            # slide within the row's band so that rows stay apart
            xy[k, 0] = x_row + rng.uniform(row_lo - lo[k][0], row_hi - hi[k][0])
        xy[row, 1] -= y_cursor / 2
        x_cursor = x_row + row_hi
    xy[:, 0] -= x_cursor / 2
    cx, cy = WORKSPACE_CENTER
    return [
        (np.array([cx + xy[k, 0], cy + xy[k, 1], TABLE_TOP_Z + obj.resting_bottom_offset(quats[k]) + 0.002]),
         quats[k])
        for k, obj in enumerate(objects)
    ]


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
    families: str | Sequence[str] | None = None,
    bin: bool = False,
) -> Scene:
    """Build, compile and settle a registered scene.

    Args:
        name: a registered scene (see :data:`SCENES`); its ``layout`` says how objects are placed.
        rng: Generator or seed; every random choice comes from it.
        n_objects: number of objects (default: the scene's).
        objects: explicit ObjectSpecs to place (overrides generation).
        objects_dir: folder of ``.obj``/``.stl`` meshes used as the object set.
        object_scale: scale applied to user meshes.
        settle_s: simulated time [s] to let the objects fall and come to rest.
        base_spec: returns the MjSpec the scene is added to (default: the arm's, ``robot.load_arm_spec``).
        randomize: called as ``randomize(spec, rng)`` before compiling (domain randomisation).
        families: object families of generated objects (``scenes.objects.resolve_families``; default: the
            primitive ``SHAPES``).
        bin: add the bin beside the workspace (:func:`add_bin`), after everything else so that every other id
            stays; it is outside the camera's view and static, so until an object is put in it the round is the
            same as without it.
    """
    import mujoco

    from robot.model import load_arm_spec
    from scenes import objects as objlib

    check_scene_name(name)
    seed = rng if isinstance(rng, int) else None
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    entry = SCENES[name]
    layout = scene_layout(name)
    if n_objects is None:
        n_objects = entry["objects"] if objects is None else len(objects)
    if isinstance(n_objects, bool) or not isinstance(n_objects, int | np.integer) or n_objects < 1:
        raise SceneError(f"number of objects must be a positive integer, got {n_objects!r}")
    pool = None
    fams = objlib.resolve_families(families)
    if objects_dir is not None:
        pool = objlib.load_mesh_objects(objects_dir, scale=object_scale)

    for _attempt in range(max_tries):
        if objects is not None:
            chosen = list(objects)[:n_objects]
        elif pool is not None:
            idx = rng.integers(0, len(pool), size=n_objects)
            chosen = [pool[int(i)] for i in idx]
        else:
            chosen = [objlib.generate_object(rng, name=f"obj{i}", families=fams) for i in range(n_objects)]
        spec = (base_spec or load_arm_spec)()
        add_environment(spec)
        placed = []
        walls_pos = None
        if layout == "box":
            poses, inner_half, top_z = box_drop_poses(rng, chosen)
            add_pile_walls(spec, inner_half, top_z - TABLE_TOP_Z + 0.02)
            walls_pos = (WORKSPACE_CENTER[0], WORKSPACE_CENTER[1], TABLE_TOP_Z)
        elif layout == "packed":
            poses = packed_poses(rng, chosen)
        else:
            poses = spawn_poses(rng, chosen, entry["pile"])
        for i, (obj, (pos, quat)) in enumerate(zip(chosen, poses, strict=True)):
            objlib.add_object(spec, obj, f"obj{i}", pos, quat)
            placed.append(SceneObject(obj, f"obj{i}"))
        if randomize is not None:
            randomize(spec, rng)
        if bin:  # last, so every other body and geom keeps its id
            add_bin(spec)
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
        if walls_pos is not None:  # settle inside the box, then take the box away and let the heap settle
            walls = model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PILE_WALLS_BODY)]
            data.mocap_pos[walls] = walls_pos
            mujoco.mj_forward(model, data)
            _settle(scene, settle_s)
            data.mocap_pos[walls] = PILE_WALLS_PARK_POS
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
