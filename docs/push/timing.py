r"""Issue 25, round 18: the CPU time of the twin check with static and with free neighbours, side by side in one
process on the same stored attempts (the first ``--attempts`` of a ``docs/calib/collect.py collect --store`` folder),
alternating the two on each attempt.

    python docs/push/timing.py data/armlabels/heldoutB docs/push/timing.json [--attempts 60]
"""

import argparse
import glob
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "docs", "twin"))


def main() -> None:
    import numpy as np
    from score import stored_attempt

    from pipelines.common.files import write_json_atomic
    from pipelines.picking.planners.twin import TwinConfig, twin_check, twin_rng
    from ranet.provenance import provenance

    p = argparse.ArgumentParser()
    p.add_argument("dir")
    p.add_argument("out")
    p.add_argument("--attempts", type=int, default=60)
    a = p.parse_args()
    files = sorted(glob.glob(os.path.join(a.dir, "*.npz")))
    if not files:
        sys.exit(f"{a.dir}: no stored rounds (<seed>.npz)")
    cpu = {"static": [], "free": []}
    for f in files:
        z = np.load(f)
        for i in range(len(z["success"])):
            if len(cpu["free"]) >= a.attempts:
                break
            frame, depth, g, _ = stored_attempt(z, i)
            for neighbours in ("static", "free"):
                t0 = time.process_time()
                twin_check(frame, depth, g, twin_rng(depth), TwinConfig(neighbours=neighbours))
                cpu[neighbours].append(time.process_time() - t0)
    out = {"attempts": len(cpu["free"]), "source": os.path.relpath(a.dir),
           **{f"{k}_cpu_s_mean": float(np.mean(v)) for k, v in cpu.items()},
           **{f"{k}_cpu_s_median": float(np.median(v)) for k, v in cpu.items()}, "provenance": provenance()}
    write_json_atomic(a.out, out)
    print({k: round(v, 3) for k, v in out.items() if k.endswith("_s_mean") or k.endswith("_s_median")})


if __name__ == "__main__":
    main()
