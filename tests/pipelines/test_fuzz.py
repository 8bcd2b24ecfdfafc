"""The fuzzing suite (``fuzz_suite.py``) runs in a fresh interpreter.

Its runner forks a child per case; a process that already started thread pools (torch's OpenMP workers, a Ray
driver, OpenVINO), as this pytest process has by the time it gets here, can deadlock in a forked child. A fresh
interpreter has none, like the ``python -m pipelines.fuzz`` command the suite tests.
"""

import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_the_fuzzing_suite_passes_in_a_fresh_interpreter():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "egl"
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-x",
                        str(pathlib.Path(__file__).with_name("fuzz_suite.py"))],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert "[100%]" in r.stdout and "F" not in r.stdout.split("[100%]")[0]
