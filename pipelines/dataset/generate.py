"""Dataset generation: settled scenes rendered with the pick pipeline's camera under domain randomisation, grasp
candidates on each object's mask tested with the floating gripper (the closed loop's protocol), the holding ones
written as Jacquard grasps; resumable through ``index.json`` (``python -m pipelines.make_dataset`` shows examples).
"""

from __future__ import annotations

import functools
import json
import math
import multiprocessing as mp
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass

import numpy as np

from pipelines.common.files import ensure_writable_dir, folder_lock, write_json_atomic
from pipelines.dataset.errors import DatasetError
from ranet.provenance import provenance
from scenes.errors import SceneError
from scenes.noise import stereo_like_depth
from scenes.objects import families_problem, load_mesh_objects

INDEX = "index.json"
REPORT = "report.json"


RANDOMIZE_PARTS = ("lights", "table", "camera", "intrinsics")
"""Domain randomisation of a dataset's scenes (evaluation scenes are never randomised): ``lights`` (positions,
intensities, headlight), ``table`` (colour and texture), ``camera`` (pose: ±4 mm, up to 1.5°), ``intrinsics``
(vertical field of view ±``FOVY_JITTER_DEG``; the frame's K follows). Object colours are drawn per object always."""
DEFAULT_RANDOMIZE = "lights,table,camera"
TRIAL_HANDS = ("floating", "arm")
"""--trial-hand: ``floating``, the floating gripper of :class:`pipelines.picking.trials.GraspTrials` (the labels so
far); ``arm``, the arm itself as the loop moves it (:meth:`pipelines.picking.planners.twin.ArmTrials.on_objects_of`:
about 2.5x the CPU of a trial; ``docs/twin/labels_arm.json``: the two agree on 72 % of sampled candidates)."""
MINE_PLANNERS = ("ranet", "ranet-dense")  # --mine-planner: the network's candidates as ranet or ranet-dense ranks them
REPEAT_JITTER_M = 0.002  # [m] a repeat's TCP moved up to this along x and y ...
REPEAT_JITTER_RAD = math.radians(3.0)  # ... and its yaw up to this (docs/judge/replay.py perturb's copies)
FOVY_JITTER_DEG = 2.0  # [deg] field-of-view jitter of the ``intrinsics`` part


@dataclass
class DatasetConfig:
    out: str  # output folder (Jacquard layout)
    scenes: int = 100  # number of scenes
    seed: int = 0  # scene i uses Generator([seed, i]); re-tests use Generator([seed, i, 1])
    objects_per_scene: int = 3  # objects per scene (the most, with min_objects)
    min_objects: int | None = None  # with it, each scene draws its object count in [min_objects, objects_per_scene]
    scene_types: str = "clutter"  # comma-separated registered scenes (layouts) drawn per scene: clutter, pile, packed
    families: str | None = None  # object families (scenes.objects.resolve_families; default: the primitive ones)
    workers: int = 1  # processes
    objects_dir: str | None = None  # folder of .obj/.stl meshes instead of procedural objects
    object_scale: float = 1.0  # scale of the user meshes
    centres: int = 4  # candidate centres per object (the mask centroid plus random mask pixels)
    angles: int = 4  # candidate angles per centre
    retests: int = 2  # kept grasps per scene re-tested with a pose jitter from another seed
    randomize: bool = True  # domain randomisation (the parts in randomize_parts); off: none
    randomize_parts: str = DEFAULT_RANDOMIZE  # comma-separated RANDOMIZE_PARTS
    states: int = 1  # states labelled per scene: after each, the object the loop would lift is taken out
    checkpoint: str | None = None  # on-policy mining: trial this network's top candidates first in every state
    mine_top: int = 8  # network candidates trialled per state (with checkpoint)
    critic: str | None = None  # with checkpoint: the network's candidates in the order of this grasp critic
    trial_physics: str = "fast"  # pipelines.picking.trials.TRIAL_PHYSICS: fast (sleeping islands, early ends), exact
    trial_lift_s: float = 0.25  # [s] a trial's 15 cm lift; pipelines.picking.trials.ARM_LIFT_S lifts like the arm
    repeats: int = 0  # with checkpoint: each network candidate also tried this many times moved (REPEAT_JITTER_*),
    # the held count written to _held_fraction.txt (how robust the grasp is, not only whether it held once)
    mine_planner: str = "ranet"  # with checkpoint: whose candidates are mined (MINE_PLANNERS)
    trial_hand: str = "floating"  # TRIAL_HANDS: who makes the trials, the floating gripper or the arm itself (the
    # loop's IK, straight descent, close, lift and hold on a copy of the scene's objects; trial_physics and
    # trial_lift_s are the floating gripper's)

    def __post_init__(self):
        if self.scenes < 1:
            raise DatasetError(f"--scenes must be >= 1, got {self.scenes}")
        if self.seed < 0:
            raise DatasetError(f"--seed must be >= 0, got {self.seed}")
        if self.objects_per_scene < 1:
            raise DatasetError(f"--objects-per-scene must be >= 1, got {self.objects_per_scene}")
        if self.min_objects is not None and not 1 <= self.min_objects <= self.objects_per_scene:
            raise DatasetError(f"the object range {self.min_objects}-{self.objects_per_scene} must be within "
                               "1..objects_per_scene")
        types = self.scene_type_list
        bad = [t for t in types if t not in SCENE_TYPES]
        if bad or not types:
            raise DatasetError(f"unknown dataset scene type {','.join(bad) or self.scene_types!r}; valid: "
                               f"{', '.join(SCENE_TYPES)}")
        why = families_problem(self.families, self.objects_dir)
        if why:
            raise DatasetError(why)
        if self.workers < 1:
            raise DatasetError(f"--workers must be >= 1, got {self.workers}")
        if self.centres < 1 or self.angles < 1:
            raise DatasetError(f"--centres and --angles must be >= 1, got {self.centres}, {self.angles}")
        if self.objects_dir is not None and not os.path.isdir(self.objects_dir):
            raise DatasetError(f"objects dir {self.objects_dir!r} does not exist")
        bad = [p for p in self.randomize_part_list if p not in RANDOMIZE_PARTS]
        if bad:
            raise DatasetError(f"unknown --randomize part {','.join(bad)!r}; valid: {', '.join(RANDOMIZE_PARTS)}")
        from pipelines.picking.trials import TRIAL_PHYSICS

        if self.trial_physics not in TRIAL_PHYSICS:
            raise DatasetError(f"unknown --trial-physics {self.trial_physics!r}; valid: {', '.join(TRIAL_PHYSICS)}")
        if not (isinstance(self.trial_lift_s, int | float) and 0.05 <= self.trial_lift_s <= 5.0):
            raise DatasetError(f"--trial-lift-s must be in [0.05, 5] seconds, got {self.trial_lift_s!r}")
        if not isinstance(self.repeats, int) or self.repeats < 0:
            raise DatasetError(f"--repeats must be an integer >= 0, got {self.repeats!r}")
        if self.repeats and self.checkpoint is None:
            raise DatasetError("--repeats re-tries the network's candidates: it needs --checkpoint")
        if self.trial_hand not in TRIAL_HANDS:
            raise DatasetError(f"unknown --trial-hand {self.trial_hand!r}; valid: {', '.join(TRIAL_HANDS)}")
        if self.mine_planner not in MINE_PLANNERS:
            raise DatasetError(f"unknown --mine-planner {self.mine_planner!r}; valid: {', '.join(MINE_PLANNERS)}")
        if self.states < 1 or self.mine_top < 1:
            raise DatasetError(f"--states and --mine-top must be >= 1, got {self.states}, {self.mine_top}")
        if self.checkpoint is not None:
            from ranet.checkpoint import load_checkpoint, resolve_paths

            for path in resolve_paths(self.checkpoint):
                if not os.path.isfile(path):
                    raise DatasetError(f"checkpoint file {path!r} does not exist")
            load_checkpoint(self.checkpoint)  # a corrupt one fails here, before the first scene
        if self.critic is not None:
            if self.checkpoint is None:
                raise DatasetError("--critic orders the network's candidates: it needs --checkpoint")
            from ranet.critic import Critic

            Critic(self.critic)  # a missing or corrupt critic (or ensemble) fails here, before the first scene


    @property
    def randomize_part_list(self) -> list[str]:
        return [p.strip() for p in self.randomize_parts.split(",") if p.strip()]

    @property
    def randomizer(self):
        """``randomize(spec, rng)`` for :func:`scenes.scene.build_scene`, or None."""
        parts = tuple(self.randomize_part_list)
        return functools.partial(randomize_scene, parts=parts) if self.randomize and parts else None

    @property
    def scene_type_list(self) -> list[str]:
        return [t.strip() for t in self.scene_types.split(",") if t.strip()]

    def layout_of(self, rng: np.random.Generator) -> tuple[str, int]:
        """Scene type and number of objects of the next scene. Draws from ``rng`` only when there is a choice,
        so datasets of one type and a fixed count are the same as before these options existed."""
        types = self.scene_type_list
        kind = types[int(rng.integers(len(types)))] if len(types) > 1 else types[0]
        n = self.objects_per_scene
        if self.min_objects is not None and self.min_objects < n:
            n = int(rng.integers(self.min_objects, n + 1))
        return kind, n


def parse_count_range(text: str) -> tuple[int | None, int]:
    """``"N"`` -> ``(None, N)``, ``"MIN-MAX"`` -> ``(MIN, MAX)``: the ``min_objects``/``objects_per_scene`` of a
    :class:`DatasetConfig`. Raises ValueError for anything else."""
    lo, sep, hi = text.partition("-")
    try:
        return (int(lo), int(hi)) if sep else (None, int(lo))
    except ValueError:
        raise ValueError(f"expected N or MIN-MAX, got {text!r}") from None


SCENE_TYPES = ("clutter", "pile", "packed")
"""Scene types of a dataset: the closed loop's ``clutter``, ``pile`` and ``packed`` layouts (one object:
``single`` for ``clutter``)."""


def scene_name(index: int) -> str:
    return f"s{index:06d}"


def randomize_scene(spec, rng: np.random.Generator, parts: tuple[str, ...] = RANDOMIZE_PARTS[:3]) -> None:
    """Domain randomisation on an MjSpec, the :data:`RANDOMIZE_PARTS` named in ``parts`` (drawn in that order
    from ``rng``, so the default parts draw as they always did)."""
    import mujoco

    from scenes.scene import CAMERA_NAME

    if "lights" in parts:
        for light in spec.lights:
            light.pos = np.asarray(light.pos) + rng.uniform(-0.3, 0.3, size=3)
            light.diffuse = np.full(3, rng.uniform(0.2, 0.55))
        spec.visual.headlight.ambient = np.full(3, rng.uniform(0.05, 0.25))
        spec.visual.headlight.diffuse = np.full(3, rng.uniform(0.1, 0.35))
    if "table" in parts:
        _randomize_table(spec, rng)
    cam = spec.camera(CAMERA_NAME)
    if "camera" in parts:
        cam.pos = np.asarray(cam.pos) + rng.normal(0, 0.004, size=3)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        ang = math.radians(rng.uniform(0, 1.5))
        dq = np.array([math.cos(ang / 2), *(math.sin(ang / 2) * axis)])
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, dq, np.asarray(cam.quat, dtype=float))
        cam.quat = q
    if "intrinsics" in parts:
        cam.fovy = float(cam.fovy) + float(rng.uniform(-FOVY_JITTER_DEG, FOVY_JITTER_DEG))


def _randomize_table(spec, rng: np.random.Generator) -> None:
    import mujoco

    base = rng.uniform(0.2, 0.8, size=3)
    spec.add_texture(name="table_tex", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=int(rng.choice([mujoco.mjtBuiltin.mjBUILTIN_FLAT, mujoco.mjtBuiltin.mjBUILTIN_CHECKER])),
                     rgb1=base, rgb2=np.clip(base + rng.uniform(-0.12, 0.12, size=3), 0, 1),
                     mark=mujoco.mjtMark.mjMARK_RANDOM, random=float(rng.uniform(0.0, 0.08)),
                     markrgb=np.clip(base * rng.uniform(0.6, 1.4), 0, 1), width=256, height=256)
    mat = spec.add_material(name="table_mat", texrepeat=rng.uniform(2, 10, size=2))
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "table_tex"
    top = spec.geom("table_top")
    top.material = "table_mat"
    top.rgba = (1, 1, 1, 1)


def _write_image(path: str, img) -> None:
    import cv2

    tmp = path + ".tmp" + os.path.splitext(path)[1]
    if not cv2.imwrite(tmp, img):
        raise DatasetError(f"cannot write {path!r}")
    os.replace(tmp, path)


def label_scene(cfg: DatasetConfig, index: int) -> dict:
    """Build one scene, then label up to ``cfg.states`` of its states (each an image ``<scene>_<k>``): render,
    trial the candidates (the network's top ones when ``cfg.checkpoint`` is set, then the sampler's), write
    the image with its positives and negatives, and go on as the loop would: the object of the first candidate
    that held (the network's first) is taken out, the heap settles, and the next state is labelled. Returns
    the scene's index entry (totals over its states, and each state in ``states``)."""
    from pipelines.picking.trials import build_trial_scene
    from scenes.camera import Camera
    from scenes.scene import CAMERA_NAME, IMAGE_SIZE

    t0 = time.process_time()
    rng = np.random.default_rng([cfg.seed, index])
    kind, n_objects = cfg.layout_of(rng)
    try:
        scene = build_trial_scene(rng, n_objects, objects_dir=cfg.objects_dir, object_scale=cfg.object_scale,
                                  randomize=cfg.randomizer, scene=kind,
                                  families=cfg.families)
    except SceneError as exc:  # e.g. objects that roll off the table on every try: no image, the dataset goes on
        return {"scene": scene_name(index), "layout": kind, "skipped": str(exc), "object_ids": [], "shapes": [],
                "grasp_objects": [], "candidates": 0, "centres": cfg.centres, "angles": cfg.angles, "trials": 0,
                "grasps": 0, "retests": 0, "retest_successes": 0, "steps": 0, "cpu_s": time.process_time() - t0}
    name = scene_name(index)
    body_to_obj = {o.body_id: f"{name}_{o.body_name}" if cfg.objects_dir is None else o.spec.name
                   for o in scene.objects}
    planner = _mining_planner(cfg.checkpoint, cfg.critic, cfg.mine_planner) if cfg.checkpoint else None
    camera = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)  # one renderer for every state
    try:
        states = _label_states(cfg, scene, index, rng, camera, planner, body_to_obj)
    finally:
        camera.close()
    entry = {"scene": name, "layout": scene.name, "object_ids": [body_to_obj[o.body_id] for o in scene.objects],
             "shapes": [o.spec.shape for o in scene.objects], "centres": cfg.centres, "angles": cfg.angles,
             "grasp_objects": [o for st in states for o in st["grasp_objects"]]}
    for key in ("candidates", "network_candidates", "trials", "grasps", "negatives", "retests", "retest_successes",
                "steps"):
        entry[key] = sum(st[key] for st in states)
    if cfg.repeats:
        entry["repeats"] = sum(st["repeats"] for st in states)
        entry["repeats_held"] = sum(st["repeats_held"] for st in states)
    if cfg.states > 1 or cfg.checkpoint:
        entry["states"] = states
    entry["cpu_s"] = time.process_time() - t0
    return entry


def _label_states(cfg: DatasetConfig, scene, index: int, rng: np.random.Generator, camera, planner,
                  body_to_obj: dict) -> list[dict]:
    """Label up to ``cfg.states`` states of a built scene (see :func:`label_scene`), drawing from the scene's
    ``rng`` after its build; returns each state's counts."""
    from pipelines.picking.trials import GraspTrials, TrialTiming

    name = scene_name(index)
    states = []
    timing = TrialTiming(lift_s=float(cfg.trial_lift_s))
    for k in range(cfg.states):
        if cfg.trial_hand == "arm":
            from pipelines.picking.planners.twin import ArmTrials

            trials = ArmTrials.on_objects_of(scene)  # a copy of this state's objects: scene is not stepped
        else:
            trials = GraspTrials(scene, timing, physics=cfg.trial_physics)
        st = _label_state(cfg, scene, trials, rng, np.random.default_rng([cfg.seed, index, 1] + ([k] if k else [])),
                          os.path.join(cfg.out, f"{name}_{k}"), planner, camera,
                          np.random.default_rng([cfg.seed, index, 2, k]))
        st["grasp_objects"] = [body_to_obj[b] for b in st.pop("kept_bodies")]
        lift = st.pop("lift")
        states.append(st)
        trials.reset()  # back to the state the trials started from
        if k + 1 == cfg.states or lift is None:
            break
        scene.park(scene.object_by_body(lift))  # the loop's removal of the lifted object
        for _ in range(int(round(SETTLE_AFTER_PICK_S / scene.model.opt.timestep))):
            _step(scene)
        if not scene.remaining():
            break
    return states


SETTLE_AFTER_PICK_S = 0.5  # [s] of physics after an object is taken out, before the next state is labelled


def _step(scene) -> None:
    import mujoco

    mujoco.mj_step(scene.model, scene.data)


def _mining_planner(checkpoint: str, critic: str | None = None, name: str = "ranet"):
    """The network planner (``name``, of :data:`MINE_PLANNERS`) whose candidates are trialled (one per process,
    loaded once)."""
    global _PLANNER
    if _PLANNER is None or _PLANNER[0] != (checkpoint, critic, name):
        from pipelines.picking.planners import RanetPlanner
        from pipelines.picking.planners.dense import DenseRanetPlanner

        cls = DenseRanetPlanner if name == "ranet-dense" else RanetPlanner
        _PLANNER = ((checkpoint, critic, name), cls(checkpoint, critic=critic))
    return _PLANNER[1]


_PLANNER = None


def _label_state(cfg: DatasetConfig, scene, trials, rng: np.random.Generator, rrng: np.random.Generator, stem: str,
                 planner, camera=None, repeat_rng: np.random.Generator | None = None) -> dict:
    """Render, trial and write one state of a scene; returns its counts, the bodies of its positives and the
    body the loop would lift next (None: nothing held). With ``cfg.repeats``, each network candidate is also
    tried that many times moved (``repeat_rng``), written to ``_held_fraction.txt``."""
    import cv2

    from pipelines.picking.trials import jitter, render_observation, sample_candidates
    from ranet.data import HELD_FRACTION_SUFFIX, NEGATIVES_SUFFIX, format_held_fraction, image_angle_to_jacquard

    frame = render_observation(scene, camera)
    net = network_candidates(planner, frame, scene, cfg.mine_top) if planner is not None else []
    cands = net + sample_candidates(frame, scene, rng, n_centres=cfg.centres, n_angles=cfg.angles)
    held = [trials.robust_trial(c, rng) for c in cands]
    kept = [c for c, ok in zip(cands, held, strict=True) if ok]
    failed = [c for c, ok in zip(cands, held, strict=True) if not ok]  # explicit negatives
    repeats = _repeat_trials(trials, net, cfg.repeats, repeat_rng) if cfg.repeats else None
    # Repeatability: re-test a few kept grasps with a new pose jitter (up to 1.5 mm, 3 deg) from another seed.
    retest_ok = 0
    sample = rrng.choice(len(kept), size=min(cfg.retests, len(kept)), replace=False) if kept else []
    for i in sample:
        c = kept[int(i)]
        pos, yaw = jitter(c, rrng)
        retest_ok += trials.trial(pos, yaw, c.opening_m, c.body).success
    mask = np.isin(frame.segmentation, [o.body_id for o in scene.objects]).astype(np.uint8) * 255
    _write_image(stem + "_RGB.png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    _write_image(stem + "_perfect_depth.tiff", frame.depth.astype(np.float32))
    _write_image(stem + "_stereo_depth.tiff", stereo_like_depth(frame.depth, rng))
    _write_image(stem + "_mask.png", mask)
    for suffix, cs in (("_grasps.txt", kept), (NEGATIVES_SUFFIX, failed)):
        lines = [f"{c.u:.2f};{c.v:.2f};{image_angle_to_jacquard(c.angle):.2f};{c.opening_px:.2f};{c.jaw_px:.2f}"
                 for c in cs]
        with open(stem + suffix + ".tmp", "w") as f:
            f.write("\n".join(lines) + ("\n" if lines else ""))
        os.replace(stem + suffix + ".tmp", stem + suffix)
    if repeats is not None:  # one line per row of _grasps.txt then _negatives.txt: held/tried, or - (not re-tried)
        of = repeats + [None] * (len(cands) - len(net))  # the sampler's candidates are not re-tried
        rows = [r for r, ok in zip(of, held, strict=True) if ok] + [r for r, ok in zip(of, held, strict=True)
                                                                     if not ok]
        with open(stem + HELD_FRACTION_SUFFIX + ".tmp", "w") as f:
            f.write("".join(format_held_fraction(r) + "\n" for r in rows))
        os.replace(stem + HELD_FRACTION_SUFFIX + ".tmp", stem + HELD_FRACTION_SUFFIX)
    net_ok = [ok for ok in held[:len(net)]]
    return {"candidates": len(cands), "network_candidates": len(net), "network_held": int(sum(net_ok)),
            "trials": trials.trials - len(sample) - sum(n for _, n in repeats or ()), "grasps": len(kept),
            "negatives": len(failed),
            "retests": len(sample), "retest_successes": int(retest_ok), "steps": trials.steps,
            **({} if repeats is None else {"repeats": sum(n for _, n in repeats),
                                           "repeats_held": sum(h for h, _ in repeats)}),
            "kept_bodies": [c.body for c in kept],
            "lift": kept[0].body if kept else None}


def _repeat_trials(trials, cands: list, n: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """(held, tried) of ``n`` trials of each candidate moved uniformly up to :data:`REPEAT_JITTER_M` and
    :data:`REPEAT_JITTER_RAD`."""
    from pipelines.picking.trials import jitter

    out = []
    for c in cands:
        held = 0
        for _ in range(n):
            pos, yaw = jitter(c, rng, REPEAT_JITTER_M, REPEAT_JITTER_RAD)
            held += trials.trial(pos, yaw, c.opening_m, c.body).success
        out.append((held, n))
    return out


def network_candidates(planner, frame, scene, top: int) -> list:
    """The network planner's first ``top`` candidates on ``frame`` as trial candidates, each aimed at the object
    under its centre or, off every object, the nearest one (the labeller may look: it is not the planner)."""
    from scipy.ndimage import distance_transform_edt

    from pipelines.picking.information import network_frame, planner_view
    from pipelines.picking.trials import PAD_WIDTH_M, Candidate

    bodies = [o.body_id for o in scene.remaining()]
    seg = frame.segmentation
    on_obj = np.isin(seg, bodies)
    if not on_obj.any():
        return []
    _, (iy, ix) = distance_transform_edt(~on_obj, return_indices=True)
    plan = planner.plan(network_frame(frame), planner_view(np.zeros(7)), np.random.default_rng(0))
    z_cam = float(frame.T_world_cam[2, 3])
    out = []
    for g in plan.grasps[:top]:
        u, v = float(g.image["u"]), float(g.image["v"])
        vi, ui = min(max(int(round(v)), 0), seg.shape[0] - 1), min(max(int(round(u)), 0), seg.shape[1] - 1)
        body = int(seg[iy[vi, ui], ix[vi, ui]])
        m_per_px = (z_cam - float(g.position[2])) / frame.K[0, 0]
        out.append(Candidate(u, v, float(g.image["angle"]), g.width_m / m_per_px, PAD_WIDTH_M / m_per_px,
                             np.asarray(g.position, float), float(g.yaw), float(g.width_m), body))
    return out


def _label(args) -> dict:
    cfg, index = args
    return label_scene(cfg, index)


def _save_index(path: str, cfg: DatasetConfig, scenes: dict) -> None:
    write_json_atomic(path, {"config": asdict(cfg), "scenes": dict(sorted(scenes.items()))}, indent=None)


def make_dataset(cfg: DatasetConfig, on_scene: Callable[[dict, int], None] | None = None,
                 on_start: Callable[[int, int], None] | None = None) -> dict:
    """Generate (or resume) the dataset; returns the report.

    ``on_start(scenes, resumed)`` is called once the inputs are checked; ``on_scene(info, done)`` after each
    scene (``done``: scenes labelled so far, resumed ones included).
    """
    out = ensure_writable_dir(cfg.out)
    with folder_lock(out, "make_dataset", DatasetError):
        return _make_dataset(cfg, out, on_scene, on_start)


def _make_dataset(cfg: DatasetConfig, out: str, on_scene, on_start) -> dict:
    index_path = os.path.join(out, INDEX)
    scenes: dict[str, dict] = {}
    if os.path.isfile(index_path):
        try:
            with open(index_path) as f:
                prev = json.load(f)
            scenes = prev["scenes"]
        except (ValueError, KeyError, TypeError):
            raise DatasetError(f"{index_path!r} is corrupt; delete it to regenerate the dataset") from None
        old = prev.get("config", {})
        # What defines the scenes must match; the label density (centres, angles) may change between runs
        # (each scene records its own).
        defaults = {"min_objects": None, "scene_types": "clutter", "families": None,  # indexes older than them
                    "states": 1, "checkpoint": None, "mine_top": 8, "randomize_parts": DEFAULT_RANDOMIZE,
                    "trial_physics": "exact", "critic": None, "trial_lift_s": 0.25, "repeats": 0,
                    "mine_planner": "ranet", "trial_hand": "floating"}
        for key in ("seed", "objects_per_scene", "objects_dir", "object_scale", "randomize", *defaults):
            if key not in old and key not in defaults:
                continue
            was = old.get(key, defaults.get(key))
            if was != getattr(cfg, key):
                raise DatasetError(f"{out!r} was generated with {key}={was!r}, not {getattr(cfg, key)!r}; "
                                   "use another --out or the same settings to resume")
    todo = [i for i in range(cfg.scenes) if scene_name(i) not in scenes]
    if cfg.objects_dir is not None and todo:
        load_mesh_objects(cfg.objects_dir, scale=cfg.object_scale)  # a bad mesh fails here, not in a worker
    if on_start is not None:
        on_start(cfg.scenes, cfg.scenes - len(todo))
    t0 = time.perf_counter()
    def done(info: dict) -> None:
        scenes[info["scene"]] = info
        if on_scene is not None:
            on_scene(info, len(scenes))
        if len(scenes) % 10 == 0:
            _save_index(index_path, cfg, scenes)

    try:
        if cfg.workers == 1:
            for i in todo:
                done(label_scene(cfg, i))
        else:
            pool = ProcessPoolExecutor(cfg.workers, mp_context=mp.get_context("spawn"))
            try:
                for info in pool.map(_label, [(cfg, i) for i in todo], chunksize=4):
                    done(info)
            except BaseException:  # Ctrl-C, SIGTERM or a failed scene: stop now; what was labelled is kept
                workers = list((getattr(pool, "_processes", None) or {}).values())  # no public handle on them
                pool.shutdown(wait=False, cancel_futures=True)
                for w in workers:  # their scenes in flight are lost either way: do not wait for them
                    w.terminate()
                raise
            pool.shutdown()
    finally:
        _save_index(index_path, cfg, scenes)
    wall = time.perf_counter() - t0
    report = summarize(scenes, wall if todo else None, cfg.workers, len(todo))
    report["provenance"] = provenance()
    write_json_atomic(os.path.join(out, REPORT), report)
    return report


def _steps_per_label(infos: list[dict]) -> float | None:
    counted = [i for i in infos if "steps" in i]
    labels = sum(i["grasps"] + i.get("negatives", 0) for i in counted)
    return sum(i["steps"] for i in counted) / labels if labels else None


def summarize(scenes: dict, wall_s: float | None, workers: int, new: int) -> dict:
    infos = list(scenes.values())
    n = len(infos)
    cpu = sum(i["cpu_s"] for i in infos)
    retests = sum(i["retests"] for i in infos)
    net = sum(st.get("network_candidates", 0) for i in infos for st in i.get("states", []))
    reps = sum(i.get("repeats", 0) for i in infos)
    return {
        "scenes": n,
        "grasps_per_scene": sum(i["grasps"] for i in infos) / max(1, n),
        "negatives_per_scene": sum(i.get("negatives", 0) for i in infos) / max(1, n),
        # trial labels (positives and explicit negatives) per CPU-second: the cost of labelling
        "labels_per_cpu_s": sum(i["grasps"] + i.get("negatives", 0) for i in infos) / cpu if cpu else 0.0,
        "positives_per_cpu_s": sum(i["grasps"] for i in infos) / cpu if cpu else 0.0,
        "trials_per_scene": sum(i["trials"] for i in infos) / max(1, n),
        "scenes_without_grasps": sum(i["grasps"] == 0 and "skipped" not in i for i in infos),
        "scenes_skipped": sum("skipped" in i for i in infos),  # could not be built (objects would not settle)
        "cpu_s_per_scene": cpu / max(1, n),
        "scenes_per_s_per_core": n / cpu if cpu else 0.0,
        "wall_s_this_run": wall_s,
        "scenes_this_run": new,
        "workers": workers,
        "retests": retests,
        "retest_success_rate": sum(i["retest_successes"] for i in infos) / retests if retests else None,
        "labels": sum(i["grasps"] + i.get("negatives", 0) for i in infos),
        "images": sum(len(i.get("states", [None])) for i in infos if "skipped" not in i),
        # on-policy mining: how many of the network's own top candidates held (its precision on these states)
        "network_candidates": net,
        # physics steps per label (scenes labelled since the count existed): what the trial physics costs
        "trial_steps_per_label": _steps_per_label(infos),
        "network_held_rate": sum(st.get("network_held", 0) for i in infos for st in i.get("states", [])) / net
        if net else None,
        # --repeats: the moved re-tries of the network's candidates, and the share of them that held
        "repeats": reps,
        "repeats_held_rate": sum(i.get("repeats_held", 0) for i in infos) / reps if reps else None,
    }
