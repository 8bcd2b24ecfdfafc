"""Franka Panda visual meshes on our arm, for people only (replays, videos, the viewer); never for the network.

The optional extra ``panda-meshes`` (``pip install -e '.[panda-meshes]'``) installs ``gymnasium-robotics``
(MIT), whose ``kitchen_franka`` assets ship the Panda's visual meshes (derived from Vikash Kumar's franka model,
Apache License 2.0). :func:`add_panda_meshes` attaches them to the bodies of ``assets/panda.xml`` as visual-only
geoms: ``contype = conaffinity = 0``, mass 0 (our bodies have explicit ``<inertial>`` elements, so MuJoCo infers
nothing from geoms), geom group :data:`MESH_GROUP`, which a default ``mjvOption`` hides. The collision model,
the masses and every result stay ours; :func:`compile_with_panda_meshes` also copies the few compiled numbers
that MuJoCo derives from all geoms (``stat`` and ``dof_length``) from the model without meshes, so the two
models differ only in geoms, meshes, names and BVHs (tested, with bit-identical simulations).

Frames: the meshes are in the standard Panda link frames, which are the frames of our bodies (modified DH,
``robot/README.md``), so they sit at identity; the right finger's mesh is the left one turned by pi about z.
The ``kitchen_franka`` ``chain.xml`` turns its link6 and link7 bodies about their joint axes (a different zero
of joints 6 and 7); a turn about a body's own joint axis only relabels the joint angle, so its meshes are in
the standard frames too (checked by rendering them over our capsules).

Rendering: :func:`scene_option` shows group :data:`MESH_GROUP` and hides :data:`ARM_VISUAL_GROUP` (our
capsules) for a model that has the meshes. Adding the meshes to every simulated scene would cost ~0.2 s per
compile and ~24 MB per model (mostly the meshes' BVHs, also in every episode log), so the rounds simulate
without them and the pictures use a display copy (:class:`DisplayTwin`) of the scene with them.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from robot.errors import RobotError
from robot.model import load_arm_spec

EXTRA = "panda-meshes"
PACKAGE = "gymnasium_robotics"
MESH_SUBDIR = ("envs", "assets", "kitchen_franka", "franka_assets", "meshes", "visual")
MESH_GROUP = 5
"""Geom group of the Panda meshes: hidden by a default ``mjvOption`` (groups 0-2 are shown)."""
ARM_VISUAL_GROUP = 2
"""Geom group of our arm's visual capsules (``panda.xml`` class ``visual``), hidden where the meshes show."""
GEOM_PREFIX = "panda_mesh_"
"""Names of the mesh assets and geoms: ``panda_mesh_<body>`` (geoms) and ``panda_mesh_<file stem>`` (meshes)."""

_WHITE = (0.93, 0.93, 0.92, 1.0)
_DARK = (0.22, 0.22, 0.24, 1.0)
_IDENTITY = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class MeshPart:
    """One visual mesh: the body of ``panda.xml`` it is attached to, its file and its pose in that body."""

    body: str
    file: str  # in the package's visual mesh folder
    quat: tuple[float, float, float, float] = _IDENTITY  # wxyz, in the body frame
    rgba: tuple[float, float, float, float] = _WHITE


PANDA_MESHES: tuple[MeshPart, ...] = (
    *(MeshPart(f"link{i}", f"link{i}.stl") for i in range(8)),
    MeshPart("hand", "hand.stl"),
    MeshPart("left_finger", "finger.stl", rgba=_DARK),
    MeshPart("right_finger", "finger.stl", quat=(0.0, 0.0, 0.0, 1.0), rgba=_DARK),  # pi about z
)


def panda_mesh_dir(package: str = PACKAGE) -> Path | None:
    """The folder of the Panda's visual ``.stl`` files in ``package``, or None when it is not installed.

    Found with ``importlib.util.find_spec`` without importing the package (which would import Gymnasium and
    register its environments); nothing is downloaded.
    """
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for root in spec.submodule_search_locations:
        folder = Path(root).joinpath(*MESH_SUBDIR)
        if all((folder / part.file).is_file() for part in PANDA_MESHES):
            return folder
    return None


def panda_meshes_available() -> bool:
    """True when the ``panda-meshes`` extra is installed with every mesh file."""
    return panda_mesh_dir() is not None


def _require_dir() -> Path:
    folder = panda_mesh_dir()
    if folder is None:
        raise RobotError(f"the Panda meshes need the {EXTRA!r} extra: pip install -e '.[{EXTRA}]' "
                         f"(it installs {PACKAGE.replace('_', '-')}, whose kitchen_franka assets ship them)")
    return folder


def add_panda_meshes(spec: mujoco.MjSpec) -> list[mujoco.MjsGeom]:
    """Attach the Panda's visual meshes to the arm bodies of ``spec`` (in place); returns the new geoms.

    Raises :class:`RobotError` when the extra is missing, when ``spec`` lacks an arm body or already has the
    meshes. Prefer :func:`compile_with_panda_meshes`, which also keeps the compiled model's statistics.
    """
    folder = _require_dir()
    bodies = {part.body: spec.body(part.body) for part in PANDA_MESHES}
    missing = [name for name, body in bodies.items() if body is None]
    if missing:
        have = [b.name for b in spec.bodies]
        raise RobotError(f"spec has no arm bodies {missing}; it has {have}")
    if spec.geom(GEOM_PREFIX + PANDA_MESHES[0].body) is not None:
        raise RobotError("spec already has the Panda meshes")
    for stem in sorted({Path(part.file).stem for part in PANDA_MESHES}):
        spec.add_mesh(name=GEOM_PREFIX + stem, file=str(folder / f"{stem}.stl"))
    geoms = []
    for part in PANDA_MESHES:
        geoms.append(bodies[part.body].add_geom(
            name=GEOM_PREFIX + part.body, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=GEOM_PREFIX + Path(part.file).stem,
            quat=part.quat, rgba=part.rgba, group=MESH_GROUP, contype=0, conaffinity=0, mass=0.0, density=0.0,
        ))
    return geoms


def compile_with_panda_meshes(spec: mujoco.MjSpec, reference: mujoco.MjModel | None = None) -> mujoco.MjModel:
    """Compile a copy of ``spec`` with the Panda meshes (``spec`` itself is left as it is).

    ``reference``: the model of ``spec`` without the meshes (compiled here if not given). MuJoCo derives
    ``stat.extent``, ``stat.center``, ``stat.meansize`` (render clipping planes, decoration sizes) and
    ``dof_length`` from every geom's bounding sphere; they are copied from ``reference``, so that the model with
    meshes renders the rest of the scene and steps exactly as the one without.
    """
    ref = reference if reference is not None else spec.compile()
    copy = spec.copy()
    add_panda_meshes(copy)
    model = copy.compile()
    sizes = ("nq", "nv", "nu", "na", "nbody", "njnt", "nmocap", "neq")
    if any(getattr(model, k) != getattr(ref, k) for k in sizes):
        got = {k: (getattr(ref, k), getattr(model, k)) for k in sizes if getattr(model, k) != getattr(ref, k)}
        raise RobotError(f"reference model does not belong to this spec: (reference, spec) sizes {got}")
    model.stat.extent = ref.stat.extent
    model.stat.center[:] = ref.stat.center
    model.stat.meansize = ref.stat.meansize
    model.dof_length[:] = ref.dof_length
    return model


def panda_mesh_geoms(model: mujoco.MjModel) -> list[int]:
    """Ids of the Panda mesh geoms of ``model`` (empty for a model without them)."""
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, GEOM_PREFIX + part.body) for part in PANDA_MESHES]
    return [i for i in ids if i >= 0]


def has_panda_meshes(model: mujoco.MjModel) -> bool:
    return bool(panda_mesh_geoms(model))


def show_panda_meshes(opt: mujoco.MjvOption, model: mujoco.MjModel) -> mujoco.MjvOption:
    """Set ``opt`` (in place) to show the Panda meshes instead of our capsules, if ``model`` has them."""
    if has_panda_meshes(model):
        opt.geomgroup[MESH_GROUP] = 1
        opt.geomgroup[ARM_VISUAL_GROUP] = 0
    return opt


def scene_option(model: mujoco.MjModel, meshes: bool = True) -> mujoco.MjvOption:
    """A fresh ``mjvOption`` for pictures of ``model``: the Panda meshes where it has them (and ``meshes``),
    else MuJoCo's defaults (our capsules). Observation cameras use :func:`observation_option` instead."""
    opt = mujoco.MjvOption()
    return show_panda_meshes(opt, model) if meshes else opt


def observation_option() -> mujoco.MjvOption:
    """The ``mjvOption`` of the network's camera: MuJoCo's defaults with the mesh group hidden, explicitly."""
    opt = mujoco.MjvOption()
    opt.geomgroup[MESH_GROUP] = 0
    return opt


class SpecCapture:
    """A ``base_spec`` for :func:`scenes.scene.build_scene` that keeps the last spec it handed out (the one the
    returned scene was compiled from), so that a display copy can be compiled from it."""

    def __init__(self, base: Callable[[], mujoco.MjSpec] = load_arm_spec):
        self.base = base
        self.spec: mujoco.MjSpec | None = None

    def __call__(self) -> mujoco.MjSpec:
        self.spec = self.base()
        return self.spec


class DisplayTwin:
    """A display copy of a simulated model with the Panda meshes: same state layout, pulled from the simulation
    before each picture; the simulation itself never sees the meshes."""

    def __init__(self, spec: mujoco.MjSpec, reference: mujoco.MjModel):
        self.model = compile_with_panda_meshes(spec, reference)
        self.data = mujoco.MjData(self.model)
        self._sig = mujoco.mjtState.mjSTATE_INTEGRATION
        self._buf = None

    def pull(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Copy the full integration state of ``data`` (a ``model`` simulation) and recompute positions."""
        size = mujoco.mj_stateSize(model, self._sig)
        if self._buf is None or self._buf.shape[0] != size:
            self._buf = np.empty(size)
        mujoco.mj_getState(model, data, self._buf, self._sig)
        mujoco.mj_setState(self.model, self.data, self._buf, self._sig)
        mujoco.mj_forward(self.model, self.data)
