"""The closed-loop pick round as Gymnasium environments: an observation is the RGB-D frame with the camera's
intrinsics and pose, an action is one top-down grasp, a step is one attempt run by the loop's own code.

    import gymnasium
    env = gymnasium.make("pipelines.envs:RanetPick-v0", scene="pile")   # imports this package, which registers
    obs, info = env.reset(seed=3)                                        # the round of pick --seed 3

Registered ids (:data:`ENV_IDS`): ``RanetPick-v0`` (pixel grasps ``u, v, angle, width_px``) and
``RanetPickWorld-v0`` (world grasps ``x, y, z, yaw, opening``). Gymnasium 1.x loads no plugins from entry
points, so the id is found once this package is imported: ``"pipelines.envs:RanetPick-v0"`` does that in
``gymnasium.make``, as does ``import pipelines.envs``.
"""

from pipelines.envs.actions import ACTIONS, PIXEL, WORLD, PixelGrasps, WorldGrasps, action_kind, is_no_grasp, no_grasp
from pipelines.envs.errors import EnvError
from pipelines.envs.pick_env import MAX_REJECTED, POLICY_PLANNER, PickEnv, PolicyPlanner, observation_space
from pipelines.envs.policies import PlannerPolicy, RandomPolicy, frame_of
from pipelines.envs.vector import make_vector_env

ENV_IDS = {"RanetPick-v0": PIXEL, "RanetPickWorld-v0": WORLD}  # id -> action kind
ENTRY_POINT = "pipelines.envs.pick_env:PickEnv"


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium (done when this package is imported; idempotent)."""
    from gymnasium.envs.registration import register, registry

    for env_id, action in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=ENTRY_POINT, kwargs={"action": action})


register_envs()

__all__ = ["ACTIONS", "ENTRY_POINT", "ENV_IDS", "MAX_REJECTED", "PIXEL", "POLICY_PLANNER", "WORLD", "EnvError",
           "PickEnv", "PixelGrasps", "PlannerPolicy", "PolicyPlanner", "RandomPolicy", "WorldGrasps", "action_kind",
           "frame_of", "is_no_grasp", "make_vector_env", "no_grasp", "observation_space", "register_envs"]
