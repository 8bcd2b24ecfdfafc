"""Every public name of :mod:`robot` imports."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import robot  # noqa: E402


def test_all_names_import():
    assert robot.__all__
    for name in robot.__all__:
        assert getattr(robot, name) is not None


def test_assets_are_package_data():
    assert robot.ARM_XML.is_file()
    assert robot.ARM_XML.parent.name == "assets"
