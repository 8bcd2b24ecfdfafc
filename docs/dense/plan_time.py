r"""Planning time of ``ranet`` against ``ranet-dense`` (issue 25, round 9), side by side in one process.

The first observation of ``ROUNDS`` held-out ``pile`` rounds (seeds from 2000000), each planned by ``ranet`` (shipped
critic), by ``ranet-dense`` as it runs (the grid only where fewer than 8 candidates reach P 0.9) and by
``ranet-dense`` with the grid forced (``dense_below`` 1.01). Medians of ``REPEATS`` plans each, after one warm-up.

    python docs/dense/plan_time.py 20 3 docs/dense/plan_time.json
"""

import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))

import numpy as np  # noqa: E402


def main(rounds: int, repeats: int, out: str) -> None:
    from pipelines.common.files import write_json_atomic
    from pipelines.picking import make_planner
    from pipelines.picking.information import network_frame, planner_view
    from ranet.provenance import provenance
    from scenes.camera import Camera
    from scenes.scene import CAMERA_NAME, IMAGE_SIZE, build_scene

    planners = {"ranet": make_planner("ranet"), "ranet-dense": make_planner("ranet-dense"),
                "ranet-dense, grid forced": make_planner("ranet-dense")}
    planners["ranet-dense, grid forced"].dense_below = 1.01
    times = {name: [] for name in planners}
    grid_used = 0
    for i in range(rounds):
        scene = build_scene("pile", np.random.default_rng(2000000 + i), families="held-out")
        cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
        frame = network_frame(cam.render(scene.data))
        cam.close()
        view = planner_view(np.zeros(7))
        for name, planner in planners.items():
            planner.plan(frame, view, np.random.default_rng(0))  # warm-up
            runs = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                res = planner.plan(frame, view, np.random.default_rng(0))
                runs.append(time.perf_counter() - t0)
            times[name].append(float(np.median(runs)))
            if name == "ranet-dense":
                grid_used += any(g.image.get("network_quality") == 0.0 for g in res.grasps)
    result = {"rounds": rounds, "repeats": repeats,
              "median_plan_s": {k: float(np.median(v)) for k, v in times.items()},
              "mean_plan_s": {k: float(np.mean(v)) for k, v in times.items()},
              "grid_added_in": grid_used, "provenance": provenance()}
    write_json_atomic(out, result)
    print(result["median_plan_s"], "grid added in", grid_used, "of", rounds)


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]), sys.argv[3])
