"""Viewpoints of the replay videos: the model's cameras, virtual free cameras, ``--view`` and ``--follow``.

A :class:`View` sets up a ``mujoco.Renderer`` scene for one frame (``update``) and then gives the pinhole
matrices of what was rendered (:func:`rendered_camera`), so that world points (the chosen grasp) can be drawn
into any view with the image conventions of :mod:`scenes.camera` (``K``, optical ``T_world_cam``).

Free cameras follow MuJoCo's ``mjvCamera``: ``azimuth`` [deg] about world z (0: looking along +x, 90: along
+y), ``elevation`` [deg] (negative: looking down), ``distance`` [m] from ``lookat`` (world, [m]); their
vertical field of view is ``model.vis.global_.fovy``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipelines.recording.errors import LogError
from scenes.scene import SCENE_VIEWS

TCP_SITE = "tcp"
# The workspace centre of the scenes (scenes.WORKSPACE_CENTER) on the table top (z = 0), see docs/CONVENTIONS.md.
_WORKSPACE = (0.50, 0.00, 0.0)


@dataclass(frozen=True)
class FreeView:
    azimuth: float  # [deg]
    elevation: float  # [deg], negative looks down
    distance: float  # [m]
    lookat: tuple[float, float, float] | None = None  # [m] world; None: the workspace centre

    def text(self) -> str:
        s = f"{self.azimuth:g},{self.elevation:g},{self.distance:g}"
        return s + ("" if self.lookat is None else "," + ",".join(f"{v:g}" for v in self.lookat))


# Virtual cameras: the scenes' viewpoint cameras (scenes.scene.SCENE_VIEWS) as free cameras, for models recorded
# before the scenes had them; a model camera of the same name takes precedence.
VIRTUAL_CAMERAS: dict[str, FreeView] = {name: FreeView(az, el, dist, tuple(look))
                                        for name, (az, el, dist, look) in SCENE_VIEWS.items()}
FOLLOW_DEFAULT = FreeView(azimuth=140.0, elevation=-25.0, distance=0.55)


def parse_view(text: str) -> FreeView:
    """``"azimuth,elevation,distance[,lookat_x,lookat_y,lookat_z]"`` (degrees, metres) -> :class:`FreeView`."""
    form = "azimuth,elevation,distance[,lookat_x,lookat_y,lookat_z] (degrees, metres), e.g. 140,-28,1.45"
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) not in (3, 6):
        raise LogError(f"--view {text!r}: expected 3 or 6 comma-separated numbers: {form}")
    vals = []
    for name, p in zip(("azimuth", "elevation", "distance", "lookat_x", "lookat_y", "lookat_z"), parts, strict=False):
        try:
            v = float(p)
        except ValueError:
            raise LogError(f"--view {text!r}: {name} {p!r} is not a number; expected {form}") from None
        if not math.isfinite(v):
            raise LogError(f"--view {text!r}: {name} must be finite, got {p!r}")
        vals.append(v)
    az, el, dist = vals[:3]
    if not -90.0 <= el <= 90.0:
        raise LogError(f"--view {text!r}: elevation must be in [-90, 90] degrees, got {el:g}")
    if not dist > 0:
        raise LogError(f"--view {text!r}: distance must be positive [m], got {dist:g}")
    return FreeView(az, el, dist, tuple(vals[3:]) if len(vals) == 6 else None)


def model_camera_names(model) -> list[str]:
    import mujoco as mj

    return [mj.mj_id2name(model, mj.mjtObj.mjOBJ_CAMERA, i) or f"camera{i}" for i in range(model.ncam)]


def camera_choices(model) -> list[str]:
    """The valid ``--camera`` names: the model's cameras, then the virtual ones it does not shadow."""
    names = model_camera_names(model)
    return names + [v for v in VIRTUAL_CAMERAS if v not in names]


class View:
    """One viewpoint: a model camera (``cam_id``) or a free camera (``free``), optionally following a site."""

    def __init__(self, name: str, cam_id: int | None = None, free: FreeView | None = None,
                 follow_site: int | None = None):
        self.name, self.cam_id, self.free, self.follow_site = name, cam_id, free, follow_site
        self._cam = None

    @property
    def is_model_camera(self) -> bool:
        return self.cam_id is not None

    def update(self, renderer, data, option=None) -> None:
        """``renderer.update_scene`` from this viewpoint (``option``: an ``mjvOption``, default MuJoCo's)."""
        if self.cam_id is not None:
            renderer.update_scene(data, camera=self.cam_id, scene_option=option)
            return
        import mujoco as mj

        if self._cam is None:
            self._cam = mj.MjvCamera()
            self._cam.type = mj.mjtCamera.mjCAMERA_FREE
            self._cam.azimuth, self._cam.elevation = self.free.azimuth, self.free.elevation
            self._cam.distance = self.free.distance
            self._cam.lookat[:] = self.free.lookat if self.free.lookat is not None else _WORKSPACE
        if self.follow_site is not None:
            self._cam.lookat[:] = data.site_xpos[self.follow_site]
        renderer.update_scene(data, camera=self._cam, scene_option=option)


def resolve_view(model, camera: str | None = None, view: str | FreeView | None = None,
                 follow: bool = False) -> View:
    """The viewpoint of ``--camera`` / ``--view`` / ``--follow`` (at most one of camera and view/follow)."""
    import mujoco as mj

    if camera is not None and (view is not None or follow):
        raise LogError(f"--camera {camera!r} cannot be combined with --view/--follow (they define a free camera)")
    if follow:
        site = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, TCP_SITE)
        if site < 0:
            sites = [mj.mj_id2name(model, mj.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)]
            raise LogError(f"--follow needs the site {TCP_SITE!r}; sites in this model: {', '.join(sites) or 'none'}")
        free = parse_view(view) if isinstance(view, str) else (view or FOLLOW_DEFAULT)
        return View("follow", free=free, follow_site=site)
    if view is not None:
        free = parse_view(view) if isinstance(view, str) else view
        return View(f"view {free.text()}", free=free)
    name = "overhead" if camera is None else camera
    names = model_camera_names(model)
    if name in names:
        return View(name, cam_id=names.index(name))
    if name in VIRTUAL_CAMERAS:
        return View(name, free=VIRTUAL_CAMERAS[name])
    if camera is None and model.ncam:  # a model without an "overhead" camera: its first one
        return View(names[0], cam_id=0)
    raise LogError(f"unknown camera {name!r}; valid cameras: {', '.join(camera_choices(model))}")


def rendered_camera(renderer, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """``K`` (3x3 [px]) and optical ``T_world_cam`` (4x4) of the scene last set up in ``renderer``.

    Read from the scene's OpenGL cameras (their average, as the mono renderer uses), so model and free cameras
    are treated alike. Square pixels, principal point at the image centre (``scenes.camera`` conventions).
    """
    import mujoco as mj

    scn = renderer.scene
    gl = mj.mjv_averageCamera(scn.camera[0], scn.camera[1])
    fwd, up = np.array(gl.forward, dtype=float), np.array(gl.up, dtype=float)
    right = np.cross(fwd, up)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, -up, fwd, np.array(gl.pos, dtype=float)
    tan_half = (float(gl.frustum_top) - float(gl.frustum_bottom)) / 2.0 / float(gl.frustum_near)
    f = (height / 2.0) / tan_half
    K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
    return K, T


def project_points(points_world, K: np.ndarray, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) of world points (N, 3) and a mask of those in front of the camera."""
    pts = np.atleast_2d(np.asarray(points_world, dtype=float))
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    p = (pts - t) @ R  # = R^T (pts - t), row-wise
    z = p[:, 2]
    front = z > 1e-6
    zs = np.where(front, z, 1.0)
    uv = np.stack([p[:, 0] / zs * K[0, 0] + K[0, 2], p[:, 1] / zs * K[1, 1] + K[1, 2]], axis=1)
    return uv, front
