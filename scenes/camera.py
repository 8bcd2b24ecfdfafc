"""Camera maths and RGB-D rendering.

Conventions
-----------
- ``K`` is the 3x3 pinhole intrinsic matrix in pixels; ``fy = (H/2) / tan(fovy/2)`` (MuJoCo's ``fovy`` is
  vertical) and square pixels, principal point at the image centre.
- ``T_world_cam`` is a 4x4 homogeneous transform of the *optical* camera frame (OpenCV convention: x right,
  y down, z forward) in the world. MuJoCo cameras look along their -z with +y up, so the optical frame is the
  MuJoCo camera frame rotated by pi about x.
- Depth is metric z-depth in metres (distance to the image plane, not along the ray), float32, HxW.
- Images are row-major: ``v`` down, ``u`` right; pixel centres at integer coordinates.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from scenes.errors import SceneError

# MuJoCo camera frame (x right, y up, z backwards) -> optical frame (x right, y down, z forward).
_MJ_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class RgbdFrame:
    """One observation: RGB (uint8 HxWx3), depth (float32 HxW, metres), intrinsics and camera pose."""

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_world_cam: np.ndarray
    segmentation: np.ndarray | None = None  # int32 HxW body id per pixel (-1: background), if rendered

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth.shape  # (H, W)


def intrinsics_from_fovy(fovy_deg: float, width: int, height: int) -> np.ndarray:
    """Pinhole intrinsics of a MuJoCo camera with vertical field of view ``fovy_deg`` [deg]."""
    if not 0.0 < fovy_deg < 180.0:
        raise SceneError(f"fovy must be in (0, 180) degrees, got {fovy_deg}")
    fy = (height / 2.0) / math.tan(math.radians(fovy_deg) / 2.0)
    return np.array(
        [[fy, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0.0, 0.0, 1.0]], dtype=np.float64
    )


def camera_pose(model, data, camera: str | int) -> np.ndarray:
    """World pose (4x4) of the optical frame of MuJoCo camera ``camera`` (name or id)."""
    cam_id = camera_id(model, camera)
    T = np.eye(4)
    T[:3, :3] = data.cam_xmat[cam_id].reshape(3, 3) @ _MJ_TO_OPTICAL
    T[:3, 3] = data.cam_xpos[cam_id]
    return T


def camera_id(model, camera: str | int) -> int:
    """Resolve a camera name or id; unknown names list the cameras that exist."""
    import mujoco

    if isinstance(camera, int | np.integer):
        if not 0 <= camera < model.ncam:
            raise SceneError(f"camera id {camera} out of range (model has {model.ncam} cameras)")
        return int(camera)
    cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam_id < 0:
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
        raise SceneError(f"unknown camera {camera!r}; cameras in this model: {', '.join(names) or 'none'}")
    return cam_id


def deproject(u: float, v: float, depth_m: float, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """World point (3,) [m] of pixel (u, v) with z-depth ``depth_m`` [m]."""
    x = (u - K[0, 2]) / K[0, 0] * depth_m
    y = (v - K[1, 2]) / K[1, 1] * depth_m
    p_cam = np.array([x, y, depth_m, 1.0])
    return (T_world_cam @ p_cam)[:3]


def project(points_world: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """Pixel coordinates (N, 2) as (u, v) of world points (N, 3); also returns nothing for points behind."""
    pts = np.atleast_2d(np.asarray(points_world, dtype=float))
    T_cam_world = np.linalg.inv(T_world_cam)
    p = pts @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    uv = p[:, :2] / p[:, 2:3]
    return np.stack([uv[:, 0] * K[0, 0] + K[0, 2], uv[:, 1] * K[1, 1] + K[1, 2]], axis=1)


def image_angle_to_world_yaw(angle_rad: float, T_world_cam: np.ndarray) -> float:
    """World yaw [rad] of the gripper closing direction for an image grasp angle.

    The image angle is measured from the image u axis towards -v (counter-clockwise as seen on screen, the
    Cornell/Jacquard convention), in (-pi/2, pi/2]. The closing direction in the image is
    (cos a, -sin a) in (u, v). We map that direction into the world through the camera rotation (valid for a
    camera looking roughly straight down) and return its yaw wrapped to (-pi/2, pi/2].
    """
    d_cam = np.array([math.cos(angle_rad), -math.sin(angle_rad), 0.0])
    d_world = T_world_cam[:3, :3] @ d_cam
    return wrap_half_pi(math.atan2(d_world[1], d_world[0]))


def world_yaw_to_image_angle(yaw_rad: float, T_world_cam: np.ndarray) -> float:
    """Inverse of :func:`image_angle_to_world_yaw`."""
    d_world = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    d_cam = T_world_cam[:3, :3].T @ d_world
    return wrap_half_pi(math.atan2(-d_cam[1], d_cam[0]))


def wrap_half_pi(angle: float) -> float:
    """Wrap an angle of a pi-symmetric direction into (-pi/2, pi/2]."""
    a = (angle + math.pi / 2.0) % math.pi - math.pi / 2.0
    return math.pi / 2.0 if a == -math.pi / 2.0 else a


class Camera:
    """Offscreen RGB-D renderer for one MuJoCo camera (EGL; set ``MUJOCO_GL=egl`` before importing mujoco)."""

    def __init__(self, model, name: str, width: int, height: int):
        self.cam_id = camera_id(model, name)
        self._open(model, name, width, height, float(model.cam_fovy[self.cam_id]))
        self._view, self.fixed_pose = self.cam_id, None  # fixed_pose: an orbit camera's optical pose

    def _open(self, model, name: str, width: int, height: int, fovy_deg: float) -> None:
        import mujoco

        from robot.visual import observation_option

        self.model, self.name = model, name
        self.width, self.height = int(width), int(height)
        if self.width > model.vis.global_.offwidth or self.height > model.vis.global_.offheight:
            raise SceneError(
                f"render size {self.width}x{self.height} exceeds the model's offscreen buffer "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}"
            )
        self._renderer = mujoco.Renderer(model, self.height, self.width)
        self._option = observation_option()  # never the Panda meshes of a display model (robot.visual)
        self.K = intrinsics_from_fovy(fovy_deg, self.width, self.height)

    @classmethod
    def orbit(cls, model, azimuth: float, elevation: float, distance: float, lookat, width: int,
              height: int) -> Camera:
        """A renderer at a free camera's pose (MuJoCo's ``mjvCamera``: azimuth and elevation [deg], distance [m],
        look-at point [m]) with the model's free-camera field of view: e.g. where a wrist camera would look from."""
        import mujoco

        from scenes.scene import view_camera_pose

        cam = cls.__new__(cls)
        cam.cam_id = -1
        cam._open(model, "orbit", width, height, float(model.vis.global_.fovy))
        view = mujoco.MjvCamera()
        view.type = mujoco.mjtCamera.mjCAMERA_FREE
        view.azimuth, view.elevation, view.distance = float(azimuth), float(elevation), float(distance)
        view.lookat[:] = np.asarray(lookat, dtype=float)
        pos, quat = view_camera_pose(azimuth, elevation, distance, lookat)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, np.asarray(quat, dtype=float))
        T = np.eye(4)
        T[:3, :3] = R.reshape(3, 3) @ _MJ_TO_OPTICAL
        T[:3, 3] = pos
        cam._view, cam.fixed_pose = view, T
        return cam

    def render(self, data, segmentation: bool = False) -> RgbdFrame:
        r = self._renderer
        r.update_scene(data, camera=self._view, scene_option=self._option)
        rgb = r.render().copy()
        depth = self.render_depth(data)
        seg = None
        if segmentation:
            seg = self.render_segmentation(data)
        pose = camera_pose(self.model, data, self.cam_id) if self.fixed_pose is None else self.fixed_pose.copy()
        return RgbdFrame(rgb, depth, self.K.copy(), pose, seg)

    def render_depth(self, data, bodies=None) -> np.ndarray:
        """Metric z-depth (float32 HxW) alone; with ``bodies`` (body ids), of their geoms alone, every other geom
        hidden (where none of them is, the far plane): e.g. an object's own underside seen through the table."""
        r = self._renderer
        r.enable_depth_rendering()
        if bodies is None:
            r.update_scene(data, camera=self._view, scene_option=self._option)
        else:
            from robot.visual import MESH_GROUP

            m = self.model
            group = m.geom_group.copy()
            m.geom_group[~np.isin(m.geom_bodyid, np.asarray(bodies, dtype=np.int64))] = MESH_GROUP  # hidden
            try:
                r.update_scene(data, camera=self._view, scene_option=self._option)
            finally:
                m.geom_group[:] = group
        depth = r.render().astype(np.float32).copy()
        r.disable_depth_rendering()
        return depth

    def render_segmentation(self, data) -> np.ndarray:
        """Body id per pixel (int32 HxW); -1 where no geom was hit."""
        import mujoco

        r = self._renderer
        r.enable_segmentation_rendering()
        r.update_scene(data, camera=self._view, scene_option=self._option)
        seg = r.render()
        r.disable_segmentation_rendering()
        geom_ids = seg[..., 0].astype(np.int64)
        obj_types = seg[..., 1]
        body = np.full(geom_ids.shape, -1, dtype=np.int32)
        is_geom = (obj_types == int(mujoco.mjtObj.mjOBJ_GEOM)) & (geom_ids >= 0)
        body[is_geom] = self.model.geom_bodyid[geom_ids[is_geom]]
        return body

    def close(self) -> None:
        self._renderer.close()


def world_height_image(depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """World z [m] of every pixel of a z-depth image: ``deproject_image(...)[..., 2]`` without the x and y."""
    coef = _height_coefficients(tuple(depth.shape), np.asarray(K, np.float64).tobytes(),
                                np.asarray(T_world_cam, np.float64)[2, :3].tobytes())
    return depth.astype(np.float64) * coef + T_world_cam[2, 3]


@functools.lru_cache(maxsize=8)
def _height_coefficients(shape: tuple[int, int], K_bytes: bytes, r2_bytes: bytes) -> np.ndarray:
    K = np.frombuffer(K_bytes, dtype=np.float64).reshape(3, 3)
    r = np.frombuffer(r2_bytes, dtype=np.float64)
    H, W = shape
    uu, vv = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    coef = r[0] * ((uu - K[0, 2]) / K[0, 0]) + r[1] * ((vv - K[1, 2]) / K[1, 1]) + r[2]
    coef.setflags(write=False)
    return coef


def deproject_image(depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """World points (H, W, 3) [m] of every pixel of a z-depth image."""
    H, W = depth.shape
    uu, vv = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    z = depth.astype(np.float64)
    p = np.stack([(uu - K[0, 2]) / K[0, 0] * z, (vv - K[1, 2]) / K[1, 1] * z, z], axis=-1)
    return p @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]


def mask_extent(mask: np.ndarray, u: float, v: float, du: float, dv: float, max_px: int) -> tuple[float, float]:
    """Distances [px] from (u, v) to the mask's boundary along +(du, dv) and -(du, dv), in 0.5 px steps."""
    ext = mask_extents(mask, u, v, np.array([du]), np.array([dv]), max_px)
    return float(ext[0, 0]), float(ext[0, 1])


def mask_extents(mask: np.ndarray, u: float, v: float, du: np.ndarray, dv: np.ndarray, max_px: int) -> np.ndarray:
    """:func:`mask_extent` for many directions at once: (N, 2) distances [px] along +(du, dv) and -(du, dv).

    Walks in 0.5 px steps: the distance is 0.5 px times the number of consecutive samples at ``t + 0.5`` that lie
    in the image and in the mask (pixel = the rounded sample position), at most ``max_px``. The walks go
    ``_WALK_CHUNK`` samples at a time, and only those still inside the mask go on."""
    H, W = mask.shape
    steps = 2 * int(math.ceil(max_px))
    padded = np.zeros((H + 2, W + 2), dtype=bool)  # a False border: a sample off the image is a miss
    padded[1:-1, 1:-1] = mask
    d = np.stack([np.asarray(du, np.float64).ravel(), np.asarray(dv, np.float64).ravel()], axis=1)
    n = len(d)
    dirs, sgn = np.concatenate([d, d]), np.repeat([1.0, -1.0], n)  # 2N walks: along +d, then along -d
    first_miss = np.full(2 * n, steps, dtype=np.int64)
    active = np.arange(2 * n)
    for start in range(0, steps, _WALK_CHUNK):
        if not len(active):
            break
        t = 0.5 * np.arange(start, min(start + _WALK_CHUNK, steps), dtype=np.float64) + 0.5
        st = sgn[active, None] * t[None, :]
        x = np.clip(np.rint(u + st * dirs[active, 0:1]), -1, W) + 1
        y = np.clip(np.rint(v + st * dirs[active, 1:2]), -1, H) + 1
        hit = padded[y.astype(np.intp), x.astype(np.intp)]
        missed = ~hit.all(axis=1)
        first_miss[active[missed]] = start + np.argmin(hit[missed], axis=1)
        active = active[~missed]
    return np.minimum(0.5 * np.stack([first_miss[:n], first_miss[n:]], axis=1), max_px)


_WALK_CHUNK = 32  # samples (16 px) per round of mask_extents' walks
