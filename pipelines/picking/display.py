"""Display copies of a round's scene with the Franka Panda meshes (:mod:`robot.visual`), for the viewer and for
replays of a logged round; the round itself always simulates its scene without them.

A round's scene is a function of its config (same seed, same scene), so the copy is rebuilt from the config with
the spec kept (:class:`robot.visual.SpecCapture`) and used only if the rebuilt model is the round's model byte for
byte (``mj_saveModel``); the meshes are then added to that spec. Anything else (the extra not installed, a scene
handed to the round by its caller, a log of older code, a user mesh folder that is gone) leaves the pictures with
the arm's own capsules and says why.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import NamedTuple

import numpy as np

from pipelines.errors import PipelineError
from pipelines.picking.config import RoundConfig
from robot.errors import RobotError
from robot.visual import EXTRA, DisplayTwin, SpecCapture, panda_meshes_available, show_panda_meshes
from scenes.errors import SceneError
from scenes.scene import Scene, build_scene

SCENE_FIELDS = ("scene", "seed", "objects", "objects_dir", "object_scale", "families", "place")
"""The fields of a :class:`RoundConfig` that decide its scene (the rest decide what the round does in it)."""
_TEXT_FIELDS = ("scene", "objects_dir", "families", "place")


def model_bytes(model) -> bytes:
    """The ``mjb`` serialisation of ``model`` (what an episode log attaches as ``model.mjb``)."""
    import mujoco

    buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return buf.tobytes()


def rebuild_scene(cfg: RoundConfig) -> tuple[Scene, object]:
    """The scene a round of ``cfg`` starts from (as :class:`~pipelines.picking.round.Round` builds it, from
    ``default_rng(cfg.seed)``) and the ``MjSpec`` it was compiled from."""
    capture = SpecCapture()
    scene = build_scene(cfg.scene, np.random.default_rng(cfg.seed), n_objects=cfg.n_objects,
                        objects_dir=cfg.objects_dir, object_scale=cfg.object_scale, families=cfg.families,
                        bin=cfg.place == "bin", base_spec=capture)
    return scene, capture.spec


def display_twin(cfg: RoundConfig, model, model_mjb: bytes | None = None) -> tuple[DisplayTwin | None, str]:
    """A :class:`~robot.visual.DisplayTwin` of ``model``, the compiled scene of a round of ``cfg`` (its ``mjb``
    bytes in ``model_mjb`` if known), or ``(None, why not)``."""
    import mujoco

    if not panda_meshes_available():
        return None, f"the {EXTRA!r} extra is not installed (pip install -e '.[{EXTRA}]')"
    n_free = int(np.count_nonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE))
    if n_free != cfg.n_objects:  # checked before building: a log's metadata is not trusted with the cost
        return None, f"the round's config has {cfg.n_objects} objects, its model {n_free}"
    try:
        scene, spec = rebuild_scene(cfg)
    except Exception as exc:  # noqa: BLE001 - a picture's nicety: whatever fails leaves the capsules, and says why
        return None, f"the round's scene could not be rebuilt ({type(exc).__name__}: {exc})"
    if model_bytes(scene.model) != (model_mjb if model_mjb is not None else model_bytes(model)):
        return None, "the scene rebuilt from the round's config is not the round's model"
    try:
        return DisplayTwin(spec, model), ""
    except (RobotError, ValueError, OSError) as exc:  # ValueError: MuJoCo's compile errors (a broken mesh file)
        return None, f"the Panda meshes could not be added ({type(exc).__name__}: {exc})"


def logged_config(metadata: dict) -> RoundConfig:
    """The scene part of the :class:`RoundConfig` a log's ``metadata`` holds (the rest left at its defaults);
    :class:`PickingError` / :class:`SceneError` if it names no valid scene."""
    if "scene" not in metadata:
        raise SceneError("the log's metadata names no scene (not a round of pipelines.pick or evaluate)")
    kw = {k: metadata[k] for k in SCENE_FIELDS if k in metadata}
    for k in _TEXT_FIELDS:  # the reader decodes JSON-looking text ("3") into numbers
        if kw.get(k) is not None and not isinstance(kw[k], str):
            kw[k] = str(kw[k])
    return RoundConfig(**kw)


class LoggedDisplay(NamedTuple):
    """What :func:`logged_display_model` found."""

    model: object | None  # the log's model with the Panda meshes, or None
    why: str  # why not ("" when ``model`` is set)
    of_round: bool  # the log's metadata is a round's config (a registered scene): the meshes were expected


def logged_display_model(metadata: dict, model, model_mjb: bytes | None = None) -> LoggedDisplay:
    """The model to draw a logged round with: ``model`` (the log's) with the Panda meshes, if possible."""
    try:
        cfg = logged_config(metadata)
    except (PipelineError, SceneError, TypeError, ValueError) as exc:
        return LoggedDisplay(None, f"the log is not of a round whose scene can be rebuilt ({exc})", False)
    twin, why = display_twin(cfg, model, model_mjb)
    return LoggedDisplay(twin.model if twin is not None else None, why, True)


class TwinViewer:
    """A passive viewer on a display twin: ``sync()`` first pulls the simulation's state into the twin (what the
    user does in the viewer changes the twin only, never the round)."""

    def __init__(self, handle, twin: DisplayTwin, model, data):
        self.handle, self.twin, self._model, self._data = handle, twin, model, data

    def sync(self) -> None:
        with self.handle.lock():
            self.twin.pull(self._model, self._data)
        self.handle.sync()

    def __getattr__(self, name):
        return getattr(self.handle, name)


@contextlib.contextmanager
def open_viewer(scene: Scene, cfg: RoundConfig) -> Iterator[object]:
    """``mujoco.viewer.launch_passive`` for a round: on a display twin with the Panda meshes where one can be
    made (:func:`display_twin`), else on the round's own model and data."""
    import mujoco.viewer

    twin, _why = display_twin(cfg, scene.model)
    if twin is None:
        with mujoco.viewer.launch_passive(scene.model, scene.data) as handle:
            yield handle
        return
    twin.pull(scene.model, scene.data)
    with mujoco.viewer.launch_passive(twin.model, twin.data) as handle:
        with handle.lock():
            show_panda_meshes(handle.opt, twin.model)
        yield TwinViewer(handle, twin, scene.model, scene.data)
