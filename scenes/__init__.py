"""scenes: the world the arm works in.

Table, overhead RGB-D camera, lights and objects (:mod:`scenes.scene`, registry :data:`SCENES`: ``single``,
``clutter``, ``pile``, ``packed``), camera maths and rendering (:mod:`scenes.camera`), procedural objects and
user meshes (:mod:`scenes.objects`, :mod:`scenes.meshes`) and depth sensor noise (:mod:`scenes.noise`).

The names below are loaded lazily, on first use: ``import scenes`` (which also runs for ``import
scenes.errors``) imports neither mujoco nor scipy, so a program can still set ``MUJOCO_GL`` (read when mujoco
is imported) after importing this package, and error-handling code pays no import cost.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # for type checkers and IDEs; at run time see __getattr__
    from scenes.camera import (
        Camera,
        RgbdFrame,
        camera_id,
        camera_pose,
        deproject,
        deproject_image,
        image_angle_to_world_yaw,
        intrinsics_from_fovy,
        mask_extent,
        project,
        world_yaw_to_image_angle,
        wrap_half_pi,
    )
    from scenes.errors import SceneError
    from scenes.meshes import MESH_EXTENSIONS, read_mesh
    from scenes.noise import DEPTH_NOISE, GAUSSIAN_SIGMA_M, apply_depth_noise, stereo_like_depth
    from scenes.objects import (
        FAMILIES,
        HELD_OUT_FAMILIES,
        HOUSEHOLD,
        SHAPES,
        GeomPart,
        ObjectSpec,
        add_object,
        generate_object,
        load_mesh_objects,
        resolve_families,
        stable_orientation,
    )
    from scenes.scene import (
        CAMERA_FOVY_DEG,
        CAMERA_NAME,
        CAMERA_POS,
        IMAGE_SIZE,
        LAYOUTS,
        SCENES,
        TABLE_TOP_Z,
        VIEW_HALF_M,
        WORKSPACE_CENTER,
        WORKSPACE_SIZE,
        Scene,
        SceneObject,
        add_environment,
        build_scene,
        check_scene_name,
        scene_layout,
        scene_names,
    )

_EXPORTS = {
    "scenes.camera": (
        "Camera", "RgbdFrame", "camera_id", "camera_pose", "deproject", "deproject_image",
        "image_angle_to_world_yaw", "intrinsics_from_fovy", "mask_extent", "project",
        "world_yaw_to_image_angle", "wrap_half_pi",
    ),
    "scenes.errors": ("SceneError",),
    "scenes.meshes": ("MESH_EXTENSIONS", "read_mesh"),
    "scenes.noise": ("DEPTH_NOISE", "GAUSSIAN_SIGMA_M", "apply_depth_noise", "stereo_like_depth"),
    "scenes.objects": (
        "FAMILIES", "HELD_OUT_FAMILIES", "HOUSEHOLD", "SHAPES", "GeomPart", "ObjectSpec", "add_object",
        "generate_object", "load_mesh_objects", "resolve_families", "stable_orientation",
    ),
    "scenes.scene": (
        "CAMERA_FOVY_DEG", "CAMERA_NAME", "CAMERA_POS", "IMAGE_SIZE", "LAYOUTS", "SCENES", "TABLE_TOP_Z",
        "VIEW_HALF_M", "WORKSPACE_CENTER", "WORKSPACE_SIZE", "Scene", "SceneObject", "add_environment",
        "build_scene", "check_scene_name", "scene_layout", "scene_names",
    ),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}
# keep __all__ (star imports, linters) and _EXPORTS (lazy loading) in step: tests/scenes/test_api.py checks it

__all__ = [
    "CAMERA_FOVY_DEG",
    "CAMERA_NAME",
    "CAMERA_POS",
    "Camera",
    "DEPTH_NOISE",
    "FAMILIES",
    "GAUSSIAN_SIGMA_M",
    "GeomPart",
    "HELD_OUT_FAMILIES",
    "HOUSEHOLD",
    "IMAGE_SIZE",
    "LAYOUTS",
    "MESH_EXTENSIONS",
    "ObjectSpec",
    "RgbdFrame",
    "SCENES",
    "SHAPES",
    "Scene",
    "SceneError",
    "SceneObject",
    "TABLE_TOP_Z",
    "VIEW_HALF_M",
    "WORKSPACE_CENTER",
    "WORKSPACE_SIZE",
    "add_environment",
    "add_object",
    "apply_depth_noise",
    "build_scene",
    "camera_id",
    "camera_pose",
    "check_scene_name",
    "deproject",
    "deproject_image",
    "generate_object",
    "image_angle_to_world_yaw",
    "intrinsics_from_fovy",
    "load_mesh_objects",
    "mask_extent",
    "project",
    "read_mesh",
    "resolve_families",
    "scene_layout",
    "scene_names",
    "stable_orientation",
    "stereo_like_depth",
    "world_yaw_to_image_angle",
    "wrap_half_pi",
]


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'scenes' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
