"""The topics of an episode log and the Foxglove messages on them (:class:`Channels`): camera images and
calibration, the network's maps, grasp candidates and the chosen grasp, transforms of every body and camera,
joint states, attempts, where objects ended, and the simulator's ``/sim/step`` and ``/sim/reset`` records."""

from __future__ import annotations

import numpy as np

from pipelines.recording.errors import LogError
from pipelines.recording.schema import (
    _JSON_OBJECT,
    ENDED_TOPIC,
    RESET_TOPIC,
    STEP_ENCODING,
    STEP_LAYOUT,
    STEP_SCHEMA,
    STEP_TOPIC,
    _grasp_rectangle,
    _mj,
    mj_quat_to_xyzw,
)
from robot.ik import top_down_quat


def stamp(t_ns: int):
    """A Foxglove timestamp for ``t_ns`` [ns]."""
    from foxglove.messages import Timestamp

    return Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


class Channels:
    """Every channel of one log, opened on the Foxglove context ``ctx`` for ``model``; ``n_step_state`` and
    ``n_input`` are the sizes of the step records' state and inputs (the ``/sim/step`` channel's metadata)."""

    def __init__(self, ctx, model, n_step_state: int, n_input: int, camera: str):
        import foxglove
        from foxglove import channels as fc

        self.model, self.camera = model, camera
        c = ctx
        self.rgb = fc.RawImageChannel("/camera/rgb", context=c)
        self.depth = fc.RawImageChannel("/camera/depth", context=c)
        self.calib = fc.CameraCalibrationChannel("/camera/calibration", context=c)
        self.maps = {k: fc.RawImageChannel(f"/ranet/{k}", context=c) for k in ("quality", "angle", "width")}
        self.cands = fc.ImageAnnotationsChannel("/grasps/candidates", context=c)
        self.chosen = fc.PoseInFrameChannel("/grasp/chosen", context=c)
        self.tf = fc.FrameTransformsChannel("/tf", context=c)
        self.joints = foxglove.Channel("/joint_states", schema=_JSON_OBJECT | {"title": "ranet.JointStates"},
                                       context=c)
        self.events = foxglove.Channel("/events", schema=_JSON_OBJECT | {"title": "ranet.Attempt"}, context=c)
        self.ended = foxglove.Channel(ENDED_TOPIC, schema=_JSON_OBJECT | {"title": "ranet.ObjectsEnded"},
                                      context=c)
        self.reset = foxglove.Channel(RESET_TOPIC, schema=_JSON_OBJECT | {"title": "ranet.StateReset"},
                                      context=c)
        self.step = foxglove.Channel(
            STEP_TOPIC, message_encoding=STEP_ENCODING,
            schema=foxglove.Schema(name=STEP_SCHEMA, encoding="", data=STEP_LAYOUT.encode()),
            metadata={"nu": str(model.nu), "n_state": str(n_step_state), "n_input": str(n_input),
                      "layout": STEP_LAYOUT},
            context=c)
        self._names()

    def _names(self) -> None:
        mj, m = _mj(), self.model
        OBJ = mj.mjtObj

        def name(obj, i, prefix):
            return mj.mj_id2name(m, obj, i) or f"{prefix}{i}"

        self._body_names = [name(OBJ.mjOBJ_BODY, i, "body") for i in range(m.nbody)]
        self._body_names[0] = "world"
        self._cam_frames = [name(OBJ.mjOBJ_CAMERA, i, "camera") + "_optical" for i in range(m.ncam)]
        scalar = (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE))
        self._joints = [j for j in range(m.njnt) if int(m.jnt_type[j]) in scalar]
        self._joint_names = [name(OBJ.mjOBJ_JOINT, j, "joint") for j in self._joints]
        self._joint_qadr = np.array([m.jnt_qposadr[j] for j in self._joints], dtype=int)
        self._joint_vadr = np.array([m.jnt_dofadr[j] for j in self._joints], dtype=int)

    # -- the simulated world ----------------------------------------------------------------------------
    def log_tf(self, data, t_ns: int, extra=None) -> None:
        """Every body's and camera's pose in the world (and ``extra``: (frame id, 4x4 world pose))."""
        from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Vector3

        st = stamp(t_ns)
        tfs = []
        xpos = data.xpos.tolist()
        xyzw = mj_quat_to_xyzw(data.xquat).tolist()
        for i in range(1, self.model.nbody):
            p, (x, y, z, w) = xpos[i], xyzw[i]
            tfs.append(FrameTransform(timestamp=st, parent_frame_id="world", child_frame_id=self._body_names[i],
                                      translation=Vector3(x=p[0], y=p[1], z=p[2]),
                                      rotation=Quaternion(x=x, y=y, z=z, w=w)))
        q = np.empty(4)
        for i, frame_name in enumerate(self._cam_frames):
            R = data.cam_xmat[i].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
            tfs.append(_tf_from_matrix(st, frame_name, R, data.cam_xpos[i], q))
        if extra is not None:
            tfs.append(_tf_from_matrix(st, extra[0], extra[1][:3, :3], extra[1][:3, 3], q))
        self.tf.log(FrameTransforms(transforms=tfs), log_time=t_ns)

    def log_joints(self, data, t_ns: int) -> None:
        self.joints.log({
            "time": float(data.time), "names": self._joint_names,
            "positions": data.qpos[self._joint_qadr].tolist(),
            "velocities": data.qvel[self._joint_vadr].tolist(),
        }, log_time=t_ns)

    # -- what the camera and the planner saw ------------------------------------------------------------
    def log_frame(self, frame, t_ns: int) -> None:
        """RGB, depth and calibration of an observation (``scenes.camera.RgbdFrame``)."""
        from foxglove.messages import CameraCalibration, RawImage

        st = stamp(t_ns)
        fid = f"{self.camera}_optical"
        rgb = np.ascontiguousarray(frame.rgb, dtype=np.uint8)
        depth = np.ascontiguousarray(frame.depth, dtype="<f4")
        h, w = depth.shape
        self.rgb.log(RawImage(timestamp=st, frame_id=fid, width=w, height=h, encoding="rgb8", step=3 * w,
                              data=rgb.tobytes()), log_time=t_ns)
        self.depth.log(RawImage(timestamp=st, frame_id=fid, width=w, height=h, encoding="32FC1", step=4 * w,
                                data=depth.tobytes()), log_time=t_ns)
        K = np.asarray(frame.K, dtype=float)
        P = np.hstack([K, np.zeros((3, 1))])
        self.calib.log(CameraCalibration(timestamp=st, frame_id=fid, width=w, height=h,
                                         distortion_model="plumb_bob", D=[0.0] * 5,
                                         K=[float(v) for v in K.ravel()], R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
                                         P=[float(v) for v in P.ravel()]), log_time=t_ns)

    def log_maps(self, quality, angle, width, t_ns: int) -> None:
        from foxglove.messages import RawImage

        st = stamp(t_ns)
        for key, arr in (("quality", quality), ("angle", angle), ("width", width)):
            a = np.ascontiguousarray(arr, dtype="<f4")
            if a.ndim != 2:
                raise LogError(f"map {key!r} must be 2-D (H x W), got shape {a.shape}")
            h, w = a.shape
            self.maps[key].log(RawImage(timestamp=st, frame_id=f"{self.camera}_optical", width=w, height=h,
                                        encoding="32FC1", step=4 * w, data=a.tobytes()), log_time=t_ns)

    def log_candidates(self, grasps, last_frame, t_ns: int) -> None:
        """Grasps (best first) as rotated rectangles and labels on the image of ``last_frame``."""
        from foxglove.messages import (
            Color,
            ImageAnnotations,
            Point2,
            PointsAnnotation,
            PointsAnnotationType,
            TextAnnotation,
        )

        st = stamp(t_ns)
        points, texts = [], []
        for rank, g in enumerate(grasps):
            box = _image_box(g, last_frame)
            if box is None:
                continue
            u, v, angle, width_px = box
            corners = _grasp_rectangle(u, v, angle, width_px, max(width_px / 2.0, 6.0))
            best = rank == 0
            color = Color(r=0.1, g=0.9, b=0.2, a=1.0) if best else Color(r=1.0, g=0.8, b=0.1, a=0.8)
            points.append(PointsAnnotation(timestamp=st, type=PointsAnnotationType.LineLoop,
                                           points=[Point2(x=float(a), y=float(b)) for a, b in corners],
                                           outline_color=color, thickness=2.0 if best else 1.0))
            texts.append(TextAnnotation(timestamp=st, position=Point2(x=float(u) + 4, y=float(v) - 4),
                                        text=f"#{rank} q={float(g.quality):.2f}", font_size=10.0, text_color=color,
                                        background_color=Color(r=0, g=0, b=0, a=0.5)))
        self.cands.log(ImageAnnotations(points=points, texts=texts), log_time=t_ns)

    def log_chosen(self, grasp: dict, t_ns: int) -> None:
        """The executed grasp (its JSON form: ``position``, ``yaw``) as a top-down pose in the world."""
        from foxglove.messages import Pose, PoseInFrame, Quaternion, Vector3

        p = [float(x) for x in grasp["position"]]
        x, y, z, w = mj_quat_to_xyzw(top_down_quat(float(grasp.get("yaw", 0.0)))).tolist()
        self.chosen.log(PoseInFrame(timestamp=stamp(t_ns), frame_id="world",
                                    pose=Pose(position=Vector3(x=p[0], y=p[1], z=p[2]),
                                              orientation=Quaternion(x=x, y=y, z=z, w=w))), log_time=t_ns)


def _tf_from_matrix(st, child: str, R, p, q):
    from foxglove.messages import FrameTransform, Quaternion, Vector3

    _mj().mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    x, y, z, w = mj_quat_to_xyzw(q).tolist()
    return FrameTransform(timestamp=st, parent_frame_id="world", child_frame_id=child,
                          translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                          rotation=Quaternion(x=x, y=y, z=z, w=w))


def _image_box(g, f):
    """(u, v, angle, width_px) of grasp ``g`` in the image of frame ``f``: its own image fields, else projected."""
    img = getattr(g, "image", None) or {}
    if all(k in img for k in ("u", "v", "angle", "width_px")):
        return float(img["u"]), float(img["v"]), float(img["angle"]), float(img["width_px"])
    if f is None:
        return None
    from scenes.camera import project, world_yaw_to_image_angle

    T = np.asarray(f.T_world_cam, dtype=float)
    p = np.asarray(g.position, dtype=float)
    (u, v), = project(p[None], f.K, T)
    depth = float((np.linalg.inv(T) @ np.append(p, 1.0))[2])
    if not (np.isfinite(u) and np.isfinite(v)) or depth <= 0:
        return None
    width_px = float(g.width_m) * float(f.K[0, 0]) / depth
    return float(u), float(v), world_yaw_to_image_angle(float(g.yaw), T), width_px
