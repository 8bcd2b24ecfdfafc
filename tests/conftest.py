"""Test-wide setup: headless rendering before anything imports mujoco."""

import os

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
