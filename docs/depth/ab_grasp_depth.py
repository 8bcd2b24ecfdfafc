"""The grasp-depth A/B of issue 25, round 6: ``evaluate`` with ``pipelines.picking.protocol.GRASP_DEPTH_M`` set to
the first argument (metres) for this process (``--workers 1``: spawned workers would not see it).

    python docs/depth/ab_grasp_depth.py 0.022 --scene pile --families seen --seed 3000000 --rounds 100 \\
        --planner ranet --collision-check observed --workers 1 --out docs/depth/seen_ab/pile_seen_0.022
"""

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))

from pipelines.picking import protocol  # noqa: E402

protocol.GRASP_DEPTH_M = float(sys.argv[1])

from pipelines._cli import run_cli  # noqa: E402
from pipelines.evaluate import main  # noqa: E402

raise SystemExit(run_cli(main, sys.argv[2:]))
