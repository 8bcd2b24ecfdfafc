"""Grasp labels from simulated grasp trials (how Jacquard was made, with our gripper and our camera).

For one settled scene: render RGB, perfect depth and segmentation with the pick pipeline's camera; sample
candidate top-down grasps on each object's mask (centres x angles, opening from the mask's extent across the
centre); drop those whose fingers would land on something; test each remaining one with a free-floating copy
of the arm's gripper (approach, descend, close, lift, hold) from the same settled state; keep the ones that
hold. Everything random comes from the Generator passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from pipelines.picking.protocol import (
    GRIPPER_MAX_OPENING_M,
    LIFT_HEIGHT_M,
    LIFT_SUCCESS_M,
    MAX_OBJECT_WIDTH_M,
    TRIAL_DESCENT_M,
    Failure,
    lift_verdict,
    opening_for,
    tcp_height_for,
)
from robot.controller import GRIPPER_SPEED_M_S
from robot.floating import FloatingGripper, load_floating_gripper_spec
from scenes.camera import Camera, RgbdFrame, deproject_image, image_angle_to_world_yaw, mask_extent, wrap_half_pi
from scenes.scene import CAMERA_NAME, IMAGE_SIZE, Scene, build_scene

PAD_WIDTH_M = 0.02  # [m] jaw size of the finger pads, written as Jacquard's "jaw"
PARK_Z_M = 1.5  # [m] the floating gripper waits here, behind the camera (out of view)


@dataclass(frozen=True)
class Candidate:
    """A candidate grasp, in the image and in the world."""

    u: float
    v: float
    angle: float  # image angle [rad], (-pi/2, pi/2]
    opening_px: float
    jaw_px: float
    position: np.ndarray  # TCP at grasp [m]
    yaw: float  # world yaw of the closing direction [rad]
    opening_m: float
    body: int  # target body id


@dataclass(frozen=True)
class TrialResult:
    success: bool
    reason: Failure | str  # '' on success, else a Failure
    rise_m: float
    slip_m: float | None = None  # [m] how far the target moved in the TCP's frame from the end of the close to the
    # end of the hold (a margin: a grasp that holds while its object slides in the pads barely holds); None when the
    # trial ended before the close did
    push_m: float | None = None  # [m] how far the target moved from the trial's start to the end of the close (the
    # descent and the closing fingers pushed it); None as slip_m
    turn_rad: float | None = None  # [rad] how far the target turned in the TCP's frame from the end of the close to
    # the end of the hold (it pivots in the pads); None as slip_m


def body_rotation(d, body: int, R_tcp: np.ndarray) -> np.ndarray:
    """The body's orientation in a TCP frame of orientation ``R_tcp`` (3, 3)."""
    return R_tcp.T @ d.xmat[body].reshape(3, 3)


def turn_angle(R0: np.ndarray, R1: np.ndarray) -> float:
    """[rad] the angle of the rotation from ``R0`` to ``R1``."""
    return float(np.arccos(np.clip((np.trace(R0.T @ R1) - 1.0) / 2.0, -1.0, 1.0)))


ARM_LIFT_S = 0.75  # [s] the arm's straight 15 cm lift at the loop's speed (GraspExecutor, speed_fraction 0.6)
"""How long the arm's lift takes: :func:`robot.trajectory.plan_path_trajectory` times the straight 15 cm line at
0.75-0.77 s across the workspace; ``TrialTiming(lift_s=ARM_LIFT_S)`` lifts like the arm (``make_dataset
--trial-lift-s``). A trial lifting in 0.25 s pulls about ten times the arm's acceleration, yet at the 12 mm grasp depth
both timings (and the arm's 0.3 s hold) agreed with the arm on the same 92.5 % of 200 attempts
(``docs/labels/agreement_lift_timing.json``), so the labels' default stays 0.25 s."""


@dataclass(frozen=True)
class TrialTiming:
    descend_s: float = 0.15
    close_s: float = 0.25
    lift_s: float = 0.25  # the labels' lift so far; ARM_LIFT_S lifts like the arm
    hold_s: float = 0.15
    pre_height_m: float = TRIAL_DESCENT_M  # [m] the protocol's values (pipelines.picking.protocol)
    lift_m: float = LIFT_HEIGHT_M
    success_rise_m: float = LIFT_SUCCESS_M


def build_trial_scene(rng: np.random.Generator, n_objects: int, objects=None, objects_dir=None,
                      object_scale: float = 1.0, randomize=None, scene: str = "clutter",
                      families=None) -> Scene:
    """A scene like the pick pipeline's ``scene`` (one object in ``clutter``: ``single``), with the floating
    gripper instead of the arm."""
    name = "single" if scene == "clutter" and n_objects == 1 else scene
    return build_scene(name, rng, n_objects=n_objects, objects=objects, objects_dir=objects_dir,
                       object_scale=object_scale, base_spec=load_floating_gripper_spec, randomize=randomize,
                       families=families)


def copy_scene(scene: Scene, arm: bool, specs=None) -> Scene:
    """A scene of ``scene``'s objects at their current poses, at rest, built on the arm's spec (``arm``) or on the
    floating gripper's; its ``objects`` are in ``scene``'s order (parked ones parked where they are). ``specs``, if
    given, are the objects' specs in their place, in the same order (e.g. a privileged ablation's other shapes)."""
    copy = build_scene("clutter", 0, objects=[o.spec for o in scene.objects] if specs is None else list(specs),
                       base_spec=None if arm else load_floating_gripper_spec, settle_s=0.0)
    for real, o in zip(scene.objects, copy.objects, strict=True):
        copy.data.qpos[o.qpos_adr:o.qpos_adr + 7] = scene.data.qpos[real.qpos_adr:real.qpos_adr + 7]
        o.removed = real.removed
    copy.data.qvel[:] = 0.0
    mujoco.mj_forward(copy.model, copy.data)
    return copy


TRIAL_PHYSICS = ("exact", "fast")
"""How a trial is simulated. ``exact``: every body every step, each trial to its end (the closed loop's physics
and the reference). ``fast``: MuJoCo's sleeping islands (bodies at rest skip collision and the solver until an
awake body touches them) and a trial ends once its verdict is known: the fingers closed on nothing, or the target
is out of the pads halfway up the lift and has not risen. ``python -m pipelines.bench_trials`` measures both: the
cost of a trial and how many verdicts differ from ``exact``, next to how many a 10 µm shift of the grasp changes
(the trial's own chaos)."""
EMPTY_OPENING_M = 0.001  # [m] fingers closer than this after the close: nothing between them (``fast``)


class GraspTrials:
    """Runs candidate grasps in a settled scene, each from the same initial state."""

    def __init__(self, scene: Scene, timing: TrialTiming = TrialTiming(), physics: str = "exact"):
        if physics not in TRIAL_PHYSICS:
            raise ValueError(f"unknown trial physics {physics!r}; valid: {', '.join(TRIAL_PHYSICS)}")
        self.scene = scene
        self.m, self.d = scene.model, scene.data
        self.gripper = FloatingGripper(self.m, self.d)
        self.timing = timing
        self.physics = physics
        self._sleep_flag = int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        self.gripper.teleport((0.5, 0.0, PARK_Z_M), 0.0, GRIPPER_MAX_OPENING_M)
        self._spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._state0 = np.empty(mujoco.mj_stateSize(self.m, self._spec))
        mujoco.mj_getState(self.m, self.d, self._state0, self._spec)
        self.trials = 0
        self.steps = 0  # physics steps run by the trials (the cost the bench reports)

    def reset(self) -> None:
        mujoco.mj_setState(self.m, self.d, self._state0, self._spec)
        mujoco.mj_forward(self.m, self.d)

    def _steps(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.m.opt.timestep)))

    def _run(self, ctrl_rows: np.ndarray, adr) -> None:
        """One physics step per row, the row written to ``ctrl[adr]`` before it."""
        m, d = self.m, self.d
        for row in ctrl_rows:
            d.ctrl[adr] = row
            mujoco.mj_step(m, d)
        self.steps += len(ctrl_rows)

    def _hold(self, n: int) -> None:
        mujoco.mj_step(self.m, self.d, nstep=n)
        self.steps += n

    def trial(self, position, yaw: float, opening_m: float, target_body: int) -> TrialResult:
        """Approach from above, descend, close, lift, hold; success if the target rose and is held."""
        m = self.m
        fast = self.physics == "fast"
        flags = m.opt.enableflags
        m.opt.enableflags = flags | self._sleep_flag if fast else flags & ~self._sleep_flag
        try:
            return self._trial(np.asarray(position, dtype=float), yaw, opening_m, target_body, fast)
        finally:
            m.opt.enableflags = flags

    def _trial(self, pos: np.ndarray, yaw: float, opening_m: float, target_body: int, fast: bool) -> TrialResult:
        m, d, g, tm = self.m, self.d, self.gripper, self.timing
        self.trials += 1
        self.reset()
        z0 = float(d.xpos[target_body][2])
        p0 = d.xpos[target_body].copy()
        top = pos + (0.0, 0.0, tm.pre_height_m)
        g.teleport(top, yaw, opening_m)
        n = self._steps(tm.descend_s)
        self._run(g.joint_targets_along(top, pos - top, _smooth(np.arange(1, n + 1) / n), yaw), g.act)
        self._hold(self._steps(0.04))
        if g.collides(exclude_bodies={target_body}):
            return TrialResult(False, Failure.COLLISION, 0.0)
        n = self._steps(tm.close_s)  # the command slews at the arm's gripper speed, as ArmController does
        self._run(g.openings(opening_m - GRIPPER_SPEED_M_S * np.arange(1, n + 1) * m.opt.timestep), [g.grip])
        if fast and g.opening() < EMPTY_OPENING_M:
            return TrialResult(False, Failure.MISSED, 0.0)  # closed on nothing
        in_pads, R_pads = self._in_tcp_frame(target_body), self._tcp_rotation(target_body)
        push = float(np.linalg.norm(d.xpos[target_body] - p0))
        n = self._steps(tm.lift_s)
        lift = g.joint_targets_along(pos, np.array([0.0, 0.0, tm.lift_m]), _smooth(np.arange(1, n + 1) / n), yaw)
        half = n // 2 + 1 if fast else n
        self._run(lift[:half], g.act)
        if fast:
            rise = float(d.xpos[target_body][2]) - z0
            if target_body not in g.touching() and rise < 0.5 * tm.success_rise_m:
                return TrialResult(False, Failure.MISSED, rise)  # out of the pads, not rising: it fell out
            self._run(lift[half:], g.act)
        self._hold(self._steps(tm.hold_s))
        if not np.all(np.isfinite(d.qpos)):
            return TrialResult(False, Failure.UNSTABLE, 0.0)
        rise = float(d.xpos[target_body][2]) - z0
        slip = float(np.linalg.norm(self._in_tcp_frame(target_body) - in_pads))
        turn = turn_angle(R_pads, self._tcp_rotation(target_body))
        held = g.touching()
        # Unlike the loop, which counts whatever object it lifted, a trial labels its candidate for the target
        # under it: another object between the pads is no label for that image position.
        if held and target_body not in held:
            return TrialResult(False, Failure.WRONG_OBJECT, rise, slip, push, turn)
        verdict = lift_verdict(target_body in held, rise, tm.success_rise_m)
        return TrialResult(not verdict, verdict, rise, slip, push, turn)

    def _in_tcp_frame(self, body: int) -> np.ndarray:
        """The body's origin in the gripper's TCP frame [m]."""
        d, tcp = self.d, self.gripper.tcp
        return d.site_xmat[tcp].reshape(3, 3).T @ (d.xpos[body] - d.site_xpos[tcp])

    def _tcp_rotation(self, body: int) -> np.ndarray:
        """The body's orientation in the gripper's TCP frame."""
        return body_rotation(self.d, body, self.d.site_xmat[self.gripper.tcp].reshape(3, 3))

    def robust_trial(self, c: Candidate, rng: np.random.Generator, jitter_m: float = 0.0015,
                     jitter_rad: float = math.radians(3.0)) -> bool:
        """A candidate is kept only if it holds at its nominal pose and at a randomly jittered one."""
        return robust_trial(self, c, rng, jitter_m, jitter_rad)


def robust_trial(trials, c: Candidate, rng: np.random.Generator, jitter_m: float = 0.0015,
                 jitter_rad: float = math.radians(3.0)) -> bool:
    """Whether ``c`` holds at its nominal pose and at one jittered from ``rng`` (the dataset's rule for a positive),
    tried by ``trials`` (:class:`GraspTrials` or the arm's :class:`~pipelines.picking.planners.twin.ArmTrials`)."""
    if not trials.trial(c.position, c.yaw, c.opening_m, c.body).success:
        return False
    pos, yaw = jitter(c, rng, jitter_m, jitter_rad)
    return trials.trial(pos, yaw, c.opening_m, c.body).success


def jitter(c: Candidate, rng: np.random.Generator, jitter_m: float = 0.0015,
           jitter_rad: float = math.radians(3.0)) -> tuple[np.ndarray, float]:
    """A candidate's TCP position and yaw perturbed uniformly by up to ``jitter_m`` [m] and ``jitter_rad``."""
    pos = c.position + np.r_[rng.uniform(-jitter_m, jitter_m, size=2), 0.0]
    return pos, c.yaw + float(rng.uniform(-jitter_rad, jitter_rad))


def _smooth(s):
    """Smoothstep: zero velocity at both ends (a float or an array)."""
    return s * s * (3.0 - 2.0 * s)


def render_observation(scene: Scene, camera: Camera | None = None) -> RgbdFrame:
    """The scene's RGB-D frame with segmentation, from ``camera`` (reused: a renderer costs more than a frame) or
    a new one."""
    if camera is not None:
        return camera.render(scene.data, segmentation=True)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    try:
        return cam.render(scene.data, segmentation=True)
    finally:
        cam.close()


def sample_candidates(frame: RgbdFrame, scene: Scene, rng: np.random.Generator, n_centres: int = 8,
                      n_angles: int = 6) -> list[Candidate]:
    """Candidate grasps on every visible object's mask, with a geometric finger-landing check."""
    seg = frame.segmentation
    pts = deproject_image(frame.depth, frame.K, frame.T_world_cam)
    heights = pts[..., 2]
    z_cam = float(frame.T_world_cam[2, 3])
    out = []
    for obj in scene.remaining():
        mask = seg == obj.body_id
        vs, us = np.nonzero(mask)
        if len(us) < 20:
            continue
        centres = [(float(us.mean()), float(vs.mean()))]
        pick = rng.choice(len(us), size=min(n_centres - 1, len(us)), replace=False)
        centres += [(float(us[i]), float(vs[i])) for i in pick]
        offset = rng.uniform(0, math.pi / n_angles)
        for uc, vc in centres:
            if not mask[int(round(vc)), int(round(uc))]:
                continue
            for k in range(n_angles):
                ang = wrap_half_pi(-math.pi / 2 + offset + k * math.pi / n_angles)
                du, dv = math.cos(ang), -math.sin(ang)
                a, b = mask_extent(mask, uc, vc, du, dv, 80)
                width_px = a + b
                if width_px < 3:
                    continue
                um, vm = uc + 0.5 * (a - b) * du, vc + 0.5 * (a - b) * dv
                ui, vi = int(round(um)), int(round(vm))
                if not (0 <= ui < seg.shape[1] and 0 <= vi < seg.shape[0]) or not mask[vi, ui]:
                    continue
                m_per_px = (z_cam - float(heights[vi, ui])) / frame.K[0, 0]
                width_m = width_px * m_per_px
                if width_m > MAX_OBJECT_WIDTH_M:
                    continue
                opening_m = opening_for(width_m)
                # Top of the object along the jaw's line.
                n_line = max(2, int(width_px))
                line = [(int(round(um + t * du)), int(round(vm + t * dv)))
                        for t in np.linspace(-width_px / 2, width_px / 2, n_line)]
                top_z = max(float(heights[y, x]) for x, y in line if 0 <= x < seg.shape[1] and 0 <= y < seg.shape[0])
                tcp_z = tcp_height_for(top_z)
                # Fingers land at +-(opening/2 + 5 mm): the surface there must be below the fingertips.
                blocked = False
                for sgn in (1.0, -1.0):
                    r = (opening_m / 2 + 0.006) / m_per_px
                    x, y = int(round(um + sgn * r * du)), int(round(vm + sgn * r * dv))
                    if 0 <= x < seg.shape[1] and 0 <= y < seg.shape[0] and heights[y, x] > tcp_z - 0.002:
                        blocked = True
                if blocked:
                    continue
                world = pts[vi, ui].copy()
                world[2] = tcp_z
                out.append(Candidate(um, vm, ang, opening_m / m_per_px, PAD_WIDTH_M / m_per_px, world,
                                     image_angle_to_world_yaw(ang, frame.T_world_cam), opening_m, obj.body_id))
    return out
