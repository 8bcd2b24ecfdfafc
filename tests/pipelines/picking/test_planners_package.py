"""``pipelines.picking.planners``: one module per planner, the shared types in ``base``, no import circle."""

import ast
import importlib
import pathlib

import numpy as np

from pipelines.picking import planners
from pipelines.picking.planners import NaivePlanner, OraclePlanner, Planner, PlanResult

PACKAGE = pathlib.Path(planners.__file__).parent


def test_every_public_name_imports_from_the_package():
    for name in planners.__all__:
        assert getattr(planners, name) is not None, name


def test_the_planner_modules_import_their_siblings_never_the_package():
    # the registry (the package's __init__) imports every planner; a planner importing the package back is
    # the circle that the old planners.py <-> sim_oracle.py pair had
    for path in PACKAGE.glob("*.py"):
        if path.name == "__init__.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                assert node.module != "pipelines.picking.planners", path.name
                assert not (node.module == "pipelines.picking" and any(a.name == "planners" for a in node.names))
        importlib.import_module(f"pipelines.picking.planners.{path.stem}")


def test_the_built_in_planners_follow_the_protocol():
    for planner in (OraclePlanner(), NaivePlanner()):
        assert isinstance(planner, Planner)
    assert not isinstance(object(), Planner)


def test_the_naive_planner_plans_on_a_rendered_frame_through_the_protocol():
    from pipelines.picking import planner_view
    from scenes.camera import Camera
    from scenes.scene import CAMERA_NAME, IMAGE_SIZE, build_scene

    scene = build_scene("single", np.random.default_rng(0))
    frame = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE).render(scene.data)
    planner: Planner = NaivePlanner()
    plan = planner.plan(frame, planner_view(np.zeros(7)), np.random.default_rng(0))
    assert isinstance(plan, PlanResult) and len(plan) >= 1
    assert all(g.position[2] > 0.0 for g in plan.grasps)
