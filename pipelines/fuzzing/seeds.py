"""The real inputs the fuzz cases mutate, produced once by the project's own writers into a seed folder.

- ``mcap/round.mcap``: a real round (``single`` scene, ``naive`` planner, seed 0) recorded by ``run_round``;
  ``mcap/tiny.mcap``: a tiny model driven by hand through :class:`~pipelines.recording.EpisodeRecorder` with
  frames, maps, candidates, a state reset and attempts (the topics the overlays read).
  ``mcap/*_unchunked.mcap``: the same records without chunks or compression (mutations then reach the messages).
- ``checkpoint/``: ``model.safetensors`` + ``config.json`` of a tiny RANET (``base_width`` 8) saved by
  :func:`ranet.checkpoint.save_checkpoint`.
- ``mesh/``: a 4 cm box as OBJ, ASCII STL and binary STL.
- ``jacquard/``: a 2-scene dataset written by :func:`pipelines.dataset.make_dataset`;
  ``cornell/01/pcd0100{r.png,d.tiff,cpos.txt}``: the same images in the Cornell layout, grasps as rectangles;
  ``image/rgb.png``, ``image/depth.tiff``: one RGB-D pair for ``detect --rgb/--depth``.

The clocks the recorder and the round read (wall-clock stamps, timings) are pinned while the seeds are
written, so the same code writes the same bytes and a case is reproducible from its seed alone.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import struct
from dataclasses import dataclass, field
from unittest import mock

import numpy as np

from pipelines.fuzzing.errors import FuzzError

SEED_VERSION = 3
_DONE = "seeds.json"

TINY_XML = """
<mujoco model="fuzz-tiny">
  <option timestep="0.002" integrator="implicitfast"/>
  <visual><global offwidth="96" offheight="64"/></visual>
  <worldbody>
    <light pos="0 0 2"/>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <camera name="overhead" pos="0 0 1.2" fovy="60"/>
    <body name="box" pos="0.2 0 0.05">
      <freejoint name="box_joint"/>
      <geom type="box" size="0.05 0.05 0.05" mass="0.2"/>
    </body>
    <body name="arm" pos="0 0 0.1">
      <joint name="hinge" type="hinge" axis="0 0 1" damping="0.5"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
    </body>
  </worldbody>
  <actuator><position name="servo" joint="hinge" kp="20"/></actuator>
</mujoco>
"""

BOX_HALF_M = 0.02
_BOX_V = [(x, y, z) for z in (-1, 1) for (x, y) in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
_BOX_F = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4), (1, 2, 6), (1, 6, 5), (2, 3, 7),
          (2, 7, 6), (3, 0, 4), (3, 4, 7)]


@dataclass(frozen=True)
class SeedInputs:
    """Paths of the seed inputs (see the module docstring)."""

    root: str

    def path(self, *parts: str) -> str:
        return os.path.join(self.root, *parts)

    def complete(self) -> bool:
        """True if a complete seed folder of this version is there."""
        try:
            with open(self.path(_DONE)) as f:
                return json.load(f).get("version") == SEED_VERSION
        except (OSError, ValueError, AttributeError):
            return False

    @property
    def sha256(self) -> dict[str, str]:
        with open(self.path(_DONE)) as f:
            return json.load(f)["sha256"]


def box_mesh() -> tuple[np.ndarray, np.ndarray]:
    return np.array(_BOX_V, dtype=np.float64) * BOX_HALF_M, np.array(_BOX_F, dtype=np.int64)


def write_obj(path: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    lines = ["# fuzz seed box", *(f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices),
             *(f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces)]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def _normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    t = vertices[faces]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def write_stl_ascii(path: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    out = ["solid box"]
    for n, tri in zip(_normals(vertices, faces), vertices[faces], strict=True):
        out += [f"  facet normal {n[0]:.6e} {n[1]:.6e} {n[2]:.6e}", "    outer loop",
                *(f"      vertex {x:.6e} {y:.6e} {z:.6e}" for x, y, z in tri), "    endloop", "  endfacet"]
    out.append("endsolid box")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def write_stl_binary(path: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    buf = bytearray(b"fuzz seed box".ljust(80, b" "))
    buf += struct.pack("<I", len(faces))
    for n, tri in zip(_normals(vertices, faces), vertices[faces], strict=True):
        buf += struct.pack("<12fH", *n, *tri.ravel(), 0)
    with open(path, "wb") as f:
        f.write(bytes(buf))


@contextlib.contextmanager
def _pinned_clock():
    """Patch the clocks the recorder (wall-clock stamps) and the round (timings) read to fixed, advancing ones."""
    state = {"ns": 1_700_000_000_000_000_000, "s": 1000.0}

    def time_ns():
        state["ns"] += 1000
        return state["ns"]

    def perf_counter():
        state["s"] += 1e-4
        return state["s"]

    with mock.patch("time.time_ns", time_ns), mock.patch("time.perf_counter", perf_counter):
        yield


def _versions_fixed():
    from pipelines.recording import writer

    return mock.patch.object(writer, "package_versions", lambda: {"fuzz-seed": str(SEED_VERSION)})


@dataclass
class _SeedGrasp:
    position: list
    yaw: float
    width_m: float
    quality: float
    image: dict = field(default_factory=dict)

    def __post_init__(self):
        self.position = np.asarray(self.position, dtype=float)


def _seed_attempt(index: int, success: bool) -> dict:
    return {"index": index, "success": success, "reason": "" if success else "missed", "object": "box",
            "shape": "box", "grasp": {"position": [0.2, 0.0, 0.05], "yaw": 0.3, "width_m": 0.06, "quality": 0.9},
            "candidates_tried": 1, "timings": {"render": 0.01, "inference": 0.02, "total": 0.5}}


def record_tiny_log(path: str, n_steps: int = 120) -> None:
    """A tiny model driven by hand: frames, maps, candidates, a teleport with state_reset, two attempts."""
    import mujoco

    from pipelines.recording import EpisodeRecorder
    from scenes.camera import RgbdFrame, camera_pose, intrinsics_from_fovy

    model = mujoco.MjModel.from_xml_string(TINY_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    w, h = 32, 24
    box = model.jnt_qposadr[model.joint("box_joint").id]

    with _pinned_clock(), _versions_fixed(), EpisodeRecorder(path, model, data, {"scene": "tiny", "planner": "fuzz",
                                                                                "seed": 0}) as rec:
        for k in range(n_steps):
            if k % 40 == 0:
                rgb = np.full((h, w, 3), 40 + k % 200, np.uint8)
                depth = np.linspace(0.9, 1.2, w * h, dtype=np.float32).reshape(h, w)
                rec.frame(RgbdFrame(rgb, depth, intrinsics_from_fovy(60.0, w, h),
                                    camera_pose(model, data, "overhead")), data)
                q = np.linspace(0, 1, w * h, dtype=np.float32).reshape(h, w)
                rec.maps(q, q * 0, q * 30)
                rec.candidates([_SeedGrasp([0.2, 0.0, 0.05], 0.3, 0.06, 0.9),
                                _SeedGrasp([0.0, 0.1, 0.05], -1.0, 0.04, 0.5,
                                       {"u": 10.0, "v": 8.0, "angle": 0.5, "width_px": 6.0})])
            data.ctrl[0] = 1.5 * math.sin(0.05 * k)
            mujoco.mj_step(model, data)
            rec.step(data)
            if k == n_steps // 2:
                data.qpos[box:box + 3] = (-0.3, 0.3, 0.05)
                data.qvel[:6] = 0.0
                mujoco.mj_forward(model, data)
                rec.state_reset(data)
            if k % 60 == 59:
                rec.attempt(_seed_attempt(k // 60, k < 60))


def rewrite_unchunked(src: str, dst: str, metadata=None) -> None:
    """The same records in the same order without chunks or compression (the other layout MCAP allows), so
    that mutations reach the messages themselves rather than a compressed chunk. ``metadata(name, dict)``, if
    given, returns each metadata record's new content (None drops it)."""
    from mcap.records import Attachment, Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    with open(src, "rb") as f, open(dst + ".tmp", "wb") as out:
        w = Writer(out, compression=CompressionType.NONE, use_chunking=False)
        w.start(profile="", library="ranet-grasp fuzz seed")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for rec in StreamReader(f, skip_magic=False).records:
            if isinstance(rec, Schema):
                schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                channels[rec.id] = w.register_channel(rec.topic, rec.message_encoding, schemas.get(rec.schema_id, 0),
                                                      dict(rec.metadata))
            elif isinstance(rec, Message):
                w.add_message(channels[rec.channel_id], rec.log_time, rec.data, rec.publish_time, rec.sequence)
            elif isinstance(rec, Attachment):
                w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
            elif isinstance(rec, Metadata):
                content = dict(rec.metadata) if metadata is None else metadata(rec.name, dict(rec.metadata))
                if content is not None:
                    w.add_metadata(rec.name, content)
        w.finish()
    os.replace(dst + ".tmp", dst)


def record_round_log(path: str) -> None:
    from pipelines.picking import RoundConfig, run_round

    with _pinned_clock(), _versions_fixed():
        run_round(RoundConfig(scene="single", planner="naive", seed=0), log_path=path)


def write_checkpoint(folder: str) -> None:
    import torch

    from ranet.checkpoint import save_checkpoint
    from ranet.data import Normalization
    from ranet.model import RanetConfig, build_model

    torch.manual_seed(0)
    save_checkpoint(folder, build_model(RanetConfig(base_width=8)), Normalization(), training={"fuzz": True})


def write_datasets(root: str) -> None:
    """Jacquard by make_dataset, then the same first image as Cornell and as a lone RGB-D pair."""
    import cv2

    from pipelines.dataset import DatasetConfig, make_dataset
    from ranet.data import image_angle_to_jacquard, read_jacquard_grasps

    jac = os.path.join(root, "jacquard")
    make_dataset(DatasetConfig(out=jac, scenes=2, seed=0, objects_per_scene=1, centres=3, angles=3, retests=0))
    os.remove(os.path.join(jac, "report.json"))  # throughput figures: not an input of the readers
    _pin_index(os.path.join(jac, "index.json"))
    stems = sorted(f[: -len("_RGB.png")] for f in os.listdir(jac) if f.endswith("_RGB.png"))
    stem = os.path.join(jac, stems[0])
    grasps = read_jacquard_grasps(stem + "_grasps.txt")
    if not grasps:  # a scene without a held grasp: give it one, so scoring has a label to match
        with open(stem + "_grasps.txt", "w") as f:
            f.write(f"112.0;112.0;{image_angle_to_jacquard(0.3):.2f};20.0;8.0\n")
        grasps = read_jacquard_grasps(stem + "_grasps.txt")
    corn = os.path.join(root, "cornell", "01")
    os.makedirs(corn, exist_ok=True)
    shutil.copyfile(stem + "_RGB.png", os.path.join(corn, "pcd0100r.png"))
    shutil.copyfile(stem + "_perfect_depth.tiff", os.path.join(corn, "pcd0100d.tiff"))
    with open(os.path.join(corn, "pcd0100cpos.txt"), "w") as f:
        for g in grasps[:8]:
            f.write("".join(f"{u:.2f} {v:.2f}\n" for u, v in g.rectangle()))
        f.write("nan nan\nnan nan\nnan nan\nnan nan\n")  # the public files have such rectangles
    with open(os.path.join(root, "cornell", "index.json"), "w") as f:
        json.dump({"scenes": {"pcd0100": {"object_ids": ["obj-a"]}}}, f)
    img = os.path.join(root, "image")
    os.makedirs(img, exist_ok=True)
    shutil.copyfile(stem + "_RGB.png", os.path.join(img, "rgb.png"))
    shutil.copyfile(stem + "_perfect_depth.tiff", os.path.join(img, "depth.tiff"))
    assert cv2.imread(os.path.join(img, "rgb.png")) is not None


def _pin_index(path: str) -> None:
    """Drop what differs between two runs of make_dataset (its output path, CPU seconds) from its index."""
    with open(path) as f:
        index = json.load(f)
    index.get("config", {})["out"] = "jacquard"
    for scene in index.get("scenes", {}).values():
        scene["cpu_s"] = 0.0
    with open(path, "w") as f:
        json.dump(index, f)


def write_meshes(folder: str) -> None:
    os.makedirs(folder, exist_ok=True)
    v, f = box_mesh()
    write_obj(os.path.join(folder, "box.obj"), v, f)
    write_stl_ascii(os.path.join(folder, "box_ascii.stl"), v, f)
    write_stl_binary(os.path.join(folder, "box_binary.stl"), v, f)


def check_seed_folder(root: str) -> None:
    """FuzzError unless ``root`` is new, empty, or a seed folder (never write into someone else's folder)."""
    if os.path.exists(root) and not os.path.isdir(root):
        raise FuzzError(f"seed folder {root!r} is a file")
    if os.path.isdir(root) and os.listdir(root) and not os.path.isfile(os.path.join(root, _DONE)):
        raise FuzzError(f"seed folder {root!r} is not empty and holds no {_DONE}: give a new or empty folder")


def make_seed_inputs(root: str) -> SeedInputs:
    """Write every seed input under ``root`` (once: an existing complete seed folder is reused)."""
    seeds = SeedInputs(os.path.abspath(root))
    done = seeds.path(_DONE)
    if seeds.complete():
        return seeds
    check_seed_folder(seeds.root)
    if os.path.isdir(seeds.root):  # an older seed folder (ours: it has seeds.json): written again
        shutil.rmtree(seeds.root)
    os.makedirs(seeds.root, exist_ok=True)
    os.makedirs(seeds.path("mcap"), exist_ok=True)
    record_round_log(seeds.path("mcap", "round.mcap"))
    record_tiny_log(seeds.path("mcap", "tiny.mcap"))
    for name in ("round", "tiny"):
        rewrite_unchunked(seeds.path("mcap", f"{name}.mcap"), seeds.path("mcap", f"{name}_unchunked.mcap"))
    write_checkpoint(seeds.path("checkpoint"))
    write_meshes(seeds.path("mesh"))
    write_datasets(seeds.root)
    sums = {}
    for dirpath, _, files in os.walk(seeds.root):
        for name in files:
            p = os.path.join(dirpath, name)
            with open(p, "rb") as f:
                sums[os.path.relpath(p, seeds.root)] = hashlib.sha256(f.read()).hexdigest()[:16]
    with open(done + ".tmp", "w") as f:
        json.dump({"version": SEED_VERSION, "sha256": dict(sorted(sums.items()))}, f, indent=1)
    os.replace(done + ".tmp", done)
    return seeds
