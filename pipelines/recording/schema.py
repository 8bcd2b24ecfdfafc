"""MCAP episode logs: one file per round, in Foxglove schemas, with enough in them for exact replay.

Topics (see ``docs/logs.md``)::

    /camera/rgb, /camera/depth          foxglove.RawImage (rgb8, 32FC1 metres)
    /camera/calibration                 foxglove.CameraCalibration
    /ranet/quality|angle|width          foxglove.RawImage (32FC1)
    /grasps/candidates                  foxglove.ImageAnnotations (rotated rectangles + labels)
    /grasp/chosen                       foxglove.PoseInFrame
    /tf                                 foxglove.FrameTransforms (every body, every camera's optical frame)
    /joint_states                       JSON: names, positions, velocities of the 1-DoF joints
    /events                             JSON: one per attempt (result, reason, timings, ...)
    /objects/ended                      JSON: where each object ended (``--place bin``), once at the end
    /sim/step                           binary (see STEP_LAYOUT): controls of every mj_step (+ state)
    /sim/reset                          JSON: a full state wherever something other than mj_step changed it

plus the attachments ``model.mjb`` (the compiled model) and ``initial_state.f64`` and the metadata
records ``episode`` (seed, scene, planner, checkpoint hash, versions) and ``replay`` (state layout).

Log times are simulation time on top of the wall-clock start of the recording, so the Foxglove timeline
is the simulated one. The only wxyz -> xyzw quaternion conversion of the project is :func:`mj_quat_to_xyzw`.
"""

from __future__ import annotations

import math
import struct
import sys

import numpy as np

FORMAT = "ranet-grasp-episode"
FORMAT_VERSION = 1
MODEL_ATTACHMENT = "model.mjb"
INITIAL_STATE_ATTACHMENT = "initial_state.f64"
STEP_TOPIC = "/sim/step"
RESET_TOPIC = "/sim/reset"
ENDED_TOPIC = "/objects/ended"
STEP_ENCODING = "x-ranet-sim-step"
STEP_SCHEMA = "ranet.SimStep"
# One /sim/step message, little-endian: header (step index uint64, sim time f64 [s], flags uint16), then
# ctrl f64[nu]; if flags & 1: state f64[mj_stateSize(STEP_STATE_SIG)]; if flags & 2: the other user
# inputs f64[mj_stateSize(INPUT_SIG)] (only logged when they change).
STEP_HEADER = struct.Struct("<QdH")
STEP_LAYOUT = "<QdH step,time,flags | f64[nu] ctrl | flags&1: f64[n_state] state | flags&2: f64[n_input] inputs"
FLAG_STATE = 1
FLAG_INPUTS = 2
TF_RATE_HZ = 50.0
CHUNK_SIZE = 256 * 1024  # [bytes] smaller chunks: a truncated file loses less
FLUSH_EVERY_S = 1.0  # [s of sim time] finish the current chunk at least this often (and at frames, attempts)

_JSON_OBJECT = {"type": "object"}
if sys.byteorder != "little":  # the binary records are written straight from native float64 arrays
    raise ImportError("pipelines.recording writes little-endian records; this machine is big-endian")


def _mj():
    import mujoco

    return mujoco


def _sigs():
    s = _mj().mjtState
    step_sig = int(s.mjSTATE_PHYSICS)  # qpos, qvel, act, history, plastic (time is in the header)
    input_sig = int(s.mjSTATE_USER) & ~int(s.mjSTATE_CTRL)  # applied forces, eq_active, mocap, userdata
    full_sig = int(s.mjSTATE_INTEGRATION)  # everything, warm start included: exact restarts
    cont_sig = int(s.mjSTATE_FULLPHYSICS) | int(s.mjSTATE_WARMSTART)  # what only mj_step may change
    return step_sig, input_sig, full_sig, cont_sig


def mj_quat_to_xyzw(q_wxyz) -> np.ndarray:
    """MuJoCo quaternion(s) (..., 4) as (w, x, y, z) -> Foxglove (x, y, z, w). The one place this happens."""
    return np.asarray(q_wxyz, dtype=float)[..., [1, 2, 3, 0]]


def _sub_slices(model, full_sig: int) -> dict[int, slice]:
    """Offsets of each single-component signature inside a state vector of signature ``full_sig``."""
    mj = _mj()
    out, off = {}, 0
    for i in range(int(mj.mjtState.mjNSTATE)):
        bit = 1 << i
        if full_sig & bit:
            n = mj.mj_stateSize(model, bit)
            out[bit] = slice(off, off + n)
            off += n
    return out


def _index(slices: list[slice]) -> np.ndarray:
    return np.concatenate([np.arange(s.start, s.stop) for s in slices]) if slices else np.zeros(0, dtype=int)


def _grasp_rectangle(u: float, v: float, angle: float, width_px: float, height_px: float) -> list[tuple[float, float]]:
    """Corners of a grasp rectangle in the image: width along the closing direction (cos a, -sin a)."""
    cu, cv = math.cos(angle), -math.sin(angle)  # closing direction in (u, v)
    pu, pv = -cv, cu  # jaw direction
    hw, hh = width_px / 2.0, height_px / 2.0
    return [(u + sw * hw * cu + sh * hh * pu, v + sw * hw * cv + sh * hh * pv)
            for sw, sh in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
