"""The public API of the scenes package: every exported name imports, and importing it is cheap."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import scenes


def test_all_is_sorted_unique_and_matches_the_lazy_exports():
    assert scenes.__all__ == sorted(set(scenes.__all__))
    assert scenes.__all__ == sorted(scenes._MODULE_OF)


@pytest.mark.parametrize("name", scenes.__all__)
def test_every_exported_name_imports(name):
    value = getattr(importlib.import_module("scenes"), name)
    assert value is not None
    namespace: dict = {}
    exec(f"from scenes import {name}", namespace)
    assert namespace[name] is value


def test_documented_names_are_exported():
    documented = {"TABLE_TOP_Z", "WORKSPACE_CENTER", "WORKSPACE_SIZE", "CAMERA_NAME", "IMAGE_SIZE", "SCENES",
                  "Scene", "SceneObject", "build_scene", "scene_names", "check_scene_name", "SceneError",
                  "Camera", "RgbdFrame", "deproject", "deproject_image", "image_angle_to_world_yaw",
                  "generate_object", "load_mesh_objects", "add_object", "DEPTH_NOISE", "apply_depth_noise",
                  "stereo_like_depth"}
    assert documented <= set(scenes.__all__)
    assert scenes.TABLE_TOP_Z == 0.0 and scenes.WORKSPACE_CENTER == (0.5, 0.0)
    assert scenes.build_scene is importlib.import_module("scenes.scene").build_scene


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        scenes.nope  # noqa: B018


def test_importing_scenes_does_not_import_mujoco():
    code = "import sys, scenes, scenes.errors; assert 'mujoco' not in sys.modules and 'scipy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
