"""Cornell and Jacquard readers, splits, network-input geometry, normalisation and augmentation.

Layouts read (the public ones):

- Cornell: ``NN/pcdXXXXr.png`` (RGB), ``NN/pcdXXXXd.tiff`` (depth), ``NN/pcdXXXXcpos.txt`` (positive
  grasps: four ``x y`` lines per rectangle, the first edge spanning the opening; rectangles with NaNs skipped),
  and, if present, ``NN/pcdXXXXcneg.txt`` (negative grasps, the same format).
  Object ids come from an optional ``index.json`` (``{"scenes": {"pcd0100": {"object_ids": [...]}}}``).
- Jacquard: ``<scene>_<id>_RGB.png`` (or the original ``<id>_<scene>_RGB.png`` inside a ``<scene>/``
  folder), ``_perfect_depth.tiff`` / ``_stereo_depth.tiff`` (metres), ``_mask.png``, ``_grasps.txt`` with
  ``x;y;θ;opening;jaw`` lines (θ in degrees, measured from +x towards +y of the image, i.e. clockwise on the
  screen because y points down). The object id of a scene is its name unless the folder root has an
  ``index.json`` ``{"scenes": {"<scene>": {"object_ids": [...]}}}``. Our extra file: ``_negatives.txt``, in the
  format of ``_grasps.txt``, holds the grasps whose trials failed (:attr:`Sample.negatives`); a dataset
  without it reads as before (no negatives), and the rectangle metric scores positives only. Our second extra
  file, ``_held_fraction.txt`` (``make_dataset --repeats``), has one line per row of ``_grasps.txt`` and then of
  ``_negatives.txt``: ``held/tried``, how many of that grasp's re-tries with its pose moved by a millimetre or
  two held, or ``-`` where it was not re-tried (:attr:`Sample.held_fraction`; nothing but the critic reads it).

Image angle convention: see :mod:`ranet.grasp` (counter-clockwise on screen, (-π/2, π/2]); Jacquard's θ is
converted by :func:`jacquard_angle_to_image`.

Network input (shared by training, evaluation and :class:`ranet.detector.GraspDetector`): the centred square
of side min(H, W) (a fixed crop, never centred on the labels), resized to ``size`` (224). Depth holes (NaN,
≤ 0) are filled with the nearest valid value; depth becomes ``clip((d - mean(d)) / depth_scale_m, ±1)``; RGB
becomes ``rgb / 255 - per-image channel mean``. Channels: ``d`` → [depth], ``rgb`` → [r, g, b],
``rgbd`` → [depth, r, g, b]. Augmentation (training only): random rotation, zoom and shift of that crop.
"""

from __future__ import annotations

import json
import math
import numbers
import os
import re
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from ranet import INPUT_SIZE
from ranet.errors import RanetError
from ranet.grasp import Grasp2D, wrap_angle

FORMATS = ("jacquard", "cornell")
SPLITS = ("image", "object", "family", "all")
INPUTS = {"d": 1, "rgb": 3, "rgbd": 4}
NEGATIVES_SUFFIX = "_negatives.txt"  # Jacquard layout: the failed trials of an image (our extra file)
HELD_FRACTION_SUFFIX = "_held_fraction.txt"  # Jacquard layout: moved re-tries of the labels (our second extra file)
DEPTH_FILES = ("perfect_depth", "stereo_depth")
MIN_SIZE, MAX_SIZE = 8, 4096  # network input side [px]: the encoder halves it three times


def jacquard_angle_to_image(theta_deg: float) -> float:
    """Jacquard file angle [deg] (clockwise on screen) → image angle [rad] in (-π/2, π/2]."""
    return wrap_angle(-math.radians(theta_deg))


def image_angle_to_jacquard(angle: float) -> float:
    """Image angle [rad] → Jacquard file angle [deg] (inverse of :func:`jacquard_angle_to_image`)."""
    return -math.degrees(wrap_angle(angle))


@dataclass(frozen=True)
class Normalization:
    """How images become network input (stored in every checkpoint)."""

    depth_scale_m: float = 0.1  # depth offsets from the image mean are divided by this [m]
    depth_clip: float = 1.0  # then clipped to ±depth_clip
    input: str = "rgbd"  # "d", "rgb" or "rgbd"
    size: int = INPUT_SIZE  # network input side [px]

    def __post_init__(self) -> None:
        if not isinstance(self.input, str) or self.input not in INPUTS:
            raise RanetError(f"unknown input {self.input!r}; choose one of {', '.join(INPUTS)}")
        for name in ("depth_scale_m", "depth_clip"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
                raise RanetError(f"normalization {name} must be a positive number, got {v!r}")
        if (isinstance(self.size, bool) or not isinstance(self.size, int) or self.size % 8
                or not MIN_SIZE <= self.size <= MAX_SIZE):
            raise RanetError(f"input size must be a multiple of 8 in [{MIN_SIZE}, {MAX_SIZE}], got {self.size!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Normalization:
        if not isinstance(data, dict):
            raise RanetError(f"normalization must be a JSON object, got {type(data).__name__}")
        try:
            return cls(**data)
        except TypeError as exc:
            raise RanetError(f"bad normalization in config: {exc}") from None


@dataclass
class Sample:
    """One labelled image in its original pixel coordinates."""

    name: str
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, holes filled
    grasps: list[Grasp2D]
    object_ids: tuple[str, ...] = ()
    negatives: list[Grasp2D] = field(default_factory=list)  # grasps whose trials failed (explicit negatives)
    # (held, tried) of the moved re-tries of each of grasps + negatives (None: not re-tried); None: no such file
    held_fraction: list[tuple[int, int] | None] | None = None


def format_held_fraction(r: tuple[int, int] | None) -> str:
    """A line of ``_held_fraction.txt``: ``held/tried`` or ``-``."""
    return "-" if r is None else f"{int(r[0])}/{int(r[1])}"


def read_held_fraction(path: str, rows: int) -> list[tuple[int, int] | None]:
    """``_held_fraction.txt`` of an image with ``rows`` labels (grasps then negatives); RanetError if it does not
    match them."""
    lines = [(k, ln.strip()) for k, ln in enumerate(_text_lines(path), 1) if ln.strip()]
    if len(lines) != rows:
        raise RanetError(f"{path}: {len(lines)} lines for {rows} labels (_grasps.txt then _negatives.txt rows)")
    out: list[tuple[int, int] | None] = []
    for k, ln in lines:
        m = re.fullmatch(r"(\d+)/(\d+)", ln)
        if ln == "-":
            out.append(None)
        elif m and 0 <= int(m[1]) <= int(m[2]) and int(m[2]) > 0:
            out.append((int(m[1]), int(m[2])))
        else:
            raise RanetError(f"{path}:{k}: expected 'held/tried' (0 <= held <= tried, tried > 0) or '-', "
                             f"got {ln[:80]!r}")
    return out


@dataclass(frozen=True)
class Entry:
    name: str
    rgb_path: str
    depth_path: str
    grasp_path: str
    object_ids: tuple[str, ...] = ()
    families: tuple[str, ...] = ()  # object family of each object (index.json "shapes"), for the family split


def fill_depth(depth: np.ndarray) -> np.ndarray:
    """Replace NaN / inf / ≤ 0 depth with the nearest valid value (all invalid → zeros)."""
    d = np.asarray(depth, dtype=np.float32)
    bad = ~np.isfinite(d) | (d <= 0)
    if not bad.any():
        return d
    if bad.all():
        return np.zeros_like(d)
    idx = ndimage.distance_transform_edt(bad, return_distances=False, return_indices=True)
    return d[tuple(idx)]


_CV_LOG_PREFIX = re.compile(r"\[\s*\w+:\d+@[\d.]+\]\s+global\s+\S+\s+")


def _decoded_quietly(path: str, flags: int) -> tuple[np.ndarray | None, str]:
    """``cv2.imread`` with what its decoders write on stderr (libpng, libtiff, OpenCV's log) caught and
    returned (raw), so a corrupt image is one error line rather than the decoder's own lines."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no stderr descriptor to redirect
        saved = None
    with tempfile.TemporaryFile() as said:
        if saved is not None:
            os.dup2(said.fileno(), 2)
        try:
            img = cv2.imread(path, flags)
        except cv2.error as exc:
            img, err = None, str(exc)
        else:
            err = ""
        finally:
            if saved is not None:
                os.dup2(saved, 2)
                os.close(saved)
        said.seek(0)
        text = said.read(16384).decode("utf-8", errors="replace")
    return img, text + ("\n" + err if err else "")


def _read_image(path: str, flags: int) -> np.ndarray:
    img, said = _decoded_quietly(path, flags)
    if img is None:
        why = " ".join(_CV_LOG_PREFIX.sub("", ln).strip() for ln in said.splitlines() if ln.strip())
        raise RanetError(f"cannot read image {path!r}" + (f": {why[:200]}" if why else
                                                         " (missing, unreadable or not an image)"))
    if said:  # it decoded: let its warnings through, as before
        sys.stderr.write(said)
    return img


def read_rgb(path: str) -> np.ndarray:
    return cv2.cvtColor(_read_image(path, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def read_depth(path: str) -> np.ndarray:
    d = _read_image(path, cv2.IMREAD_UNCHANGED)
    if d.ndim != 2:
        raise RanetError(f"depth image {path!r} has shape {d.shape}, expected (H, W)")
    return fill_depth(d.astype(np.float32))


def _text_lines(path: str) -> list[str]:
    """The lines of a text label file; RanetError naming the file if it cannot be read as UTF-8 text."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise RanetError(f"cannot read {path!r}: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise RanetError(f"{path}: not a text file (byte {exc.start} is not UTF-8)") from None


def read_cornell_grasps(path: str) -> list[Grasp2D]:
    vals = []
    for n, line in enumerate(_text_lines(path), 1):
        parts = line.split()
        if len(parts) == 2:
            try:
                vals.append([float(parts[0]), float(parts[1])])
            except ValueError:
                raise RanetError(f"{path}:{n}: expected 'x y' (two numbers), got {line.strip()[:80]!r}") from None
    out = []
    for i in range(0, len(vals) - len(vals) % 4, 4):
        rect = np.array(vals[i:i + 4])
        if np.isfinite(rect).all():
            out.append(Grasp2D.from_rectangle(rect))
    return out


def read_jacquard_grasps(path: str) -> list[Grasp2D]:
    out = []
    for n, line in enumerate(_text_lines(path), 1):
        line = line.strip()
        if not line:
            continue
        try:
            x, y, theta, opening, jaw = (float(v) for v in line.split(";")[:5])
        except ValueError:
            raise RanetError(f"{path}:{n}: expected 'x;y;theta;opening;jaw', got {line[:80]!r}") from None
        if not all(math.isfinite(v) for v in (x, y, theta, opening, jaw)):
            raise RanetError(f"{path}:{n}: expected finite numbers 'x;y;theta;opening;jaw', got {line[:80]!r}")
        out.append(Grasp2D((x, y), jacquard_angle_to_image(theta), opening, jaw))
    return out


def _read_index(root: Path) -> dict[str, tuple[tuple[str, ...], tuple[str, ...]]]:
    """scene -> (object ids, object families) from ``root/index.json`` (empty without one)."""
    path = root / "index.json"
    if not path.is_file():
        return {}
    try:
        scenes = json.loads(path.read_text())["scenes"]
        return {str(k): (tuple(str(o) for o in v.get("object_ids", [])),
                         tuple(str(f) for f in v.get("shapes", [])))
                for k, v in scenes.items()}
    except (ValueError, KeyError, AttributeError, TypeError) as exc:
        raise RanetError(f"bad {path}: expected {{'scenes': {{name: {{'object_ids': [...]}}}}}} ({exc})") from None


class GraspDataset:
    """A list of :class:`Entry` plus a reader for them (see :func:`open_dataset`)."""

    format = ""

    def __init__(self, root: str | os.PathLike, entries: list[Entry]) -> None:
        self.root = str(root)
        self.entries = entries
        if not entries:
            raise RanetError(f"no {self.format} images found under {self.root!r}")

    def __len__(self) -> int:
        return len(self.entries)

    def read_grasps(self, path: str) -> list[Grasp2D]:
        raise NotImplementedError

    def negatives_path(self, grasp_path: str) -> str:
        """The file of a label file's explicit negatives (it may not exist)."""
        raise NotImplementedError

    def held_fraction_path(self, grasp_path: str) -> str | None:
        """The file of a label file's re-tries (it may not exist; None: the layout has none)."""
        return None

    def load(self, entry: Entry) -> Sample:
        neg = self.negatives_path(entry.grasp_path)
        s = Sample(entry.name, read_rgb(entry.rgb_path), read_depth(entry.depth_path),
                   self.read_grasps(entry.grasp_path), entry.object_ids,
                   self.read_grasps(neg) if os.path.isfile(neg) else [])
        hf = self.held_fraction_path(entry.grasp_path)
        if hf is not None and os.path.isfile(hf):
            s.held_fraction = read_held_fraction(hf, len(s.grasps) + len(s.negatives))
        return s


class CornellDataset(GraspDataset):
    format = "cornell"

    def __init__(self, root: str | os.PathLike) -> None:
        root = Path(root)
        index = _read_index(root)
        entries = []
        for cpos in sorted(root.glob("*/pcd*cpos.txt")):
            stem = cpos.name[: -len("cpos.txt")]
            rgb, depth = cpos.with_name(stem + "r.png"), cpos.with_name(stem + "d.tiff")
            if rgb.is_file() and depth.is_file():
                ids, fams = index.get(stem, ((), ()))
                entries.append(Entry(stem, str(rgb), str(depth), str(cpos), ids, fams))
        super().__init__(root, entries)

    def read_grasps(self, path: str) -> list[Grasp2D]:
        return read_cornell_grasps(path)

    def negatives_path(self, grasp_path: str) -> str:
        return grasp_path[: -len("cpos.txt")] + "cneg.txt"


def _jacquard_scene(path: Path) -> tuple[str, str]:
    """(scene, image id) of a ``..._RGB.png`` file in either naming order."""
    parts = path.name[: -len("_RGB.png")].split("_")
    if len(parts) > 1 and parts[0].isdigit() and "_".join(parts[1:]) == path.parent.name:
        return "_".join(parts[1:]), parts[0]  # original Jacquard: <scene>/<id>_<scene>_RGB.png
    if len(parts) > 1 and parts[-1].isdigit():
        return "_".join(parts[:-1]), parts[-1]
    if len(parts) > 1 and parts[0].isdigit():
        return "_".join(parts[1:]), parts[0]
    return "_".join(parts), ""


class JacquardDataset(GraspDataset):
    format = "jacquard"

    def __init__(self, root: str | os.PathLike, depth: str = "perfect_depth") -> None:
        if depth not in DEPTH_FILES:
            raise RanetError(f"unknown depth file {depth!r}; choose one of {', '.join(DEPTH_FILES)}")
        root = Path(root)
        indexes: dict[Path, dict] = {}  # a folder's own index.json, else the root's: datasets can be merged
        entries = []
        for rgb in sorted(root.rglob("*_RGB.png")):
            stem = str(rgb)[: -len("_RGB.png")]
            dpath, gpath = Path(f"{stem}_{depth}.tiff"), Path(f"{stem}_grasps.txt")
            if not (dpath.is_file() and gpath.is_file()):
                continue
            scene, _ = _jacquard_scene(rgb)
            folder = rgb.parent
            while folder != root and not (folder / "index.json").is_file():
                folder = folder.parent
            if folder not in indexes:
                indexes[folder] = _read_index(folder)
            ids, fams = indexes[folder].get(scene, ((scene,), ()))
            prefix = "" if folder == root else f"{folder.relative_to(root).as_posix()}/"
            entries.append(Entry(Path(stem).name, str(rgb), str(dpath), str(gpath),
                                 tuple(prefix + o for o in ids), fams))
        super().__init__(root, entries)

    def read_grasps(self, path: str) -> list[Grasp2D]:
        return read_jacquard_grasps(path)

    def negatives_path(self, grasp_path: str) -> str:
        return grasp_path[: -len("_grasps.txt")] + NEGATIVES_SUFFIX

    def held_fraction_path(self, grasp_path: str) -> str:
        return grasp_path[: -len("_grasps.txt")] + HELD_FRACTION_SUFFIX


def open_dataset(root: str | os.PathLike, format: str, depth: str = "perfect_depth") -> GraspDataset:
    """Open a dataset folder; ``format`` is "jacquard" or "cornell"."""
    if format not in FORMATS:
        raise RanetError(f"unknown dataset format {format!r}; choose one of {', '.join(FORMATS)}")
    if not os.path.isdir(root):
        raise RanetError(f"dataset folder {os.fspath(root)!r} does not exist")
    return CornellDataset(root) if format == "cornell" else JacquardDataset(root, depth)


def split_entries(entries: list[Entry], split: str, seed: int = 0, test_fraction: float = 0.2,
                  holdout_families: Sequence[str] = ()) -> tuple[list[Entry], list[Entry]]:
    """(train, test). ``image``: seeded shuffle of images; ``object``: seeded shuffle of groups of images that
    share objects, so no object is on both sides and no image is dropped; ``family``: the images whose
    objects all belong to ``holdout_families`` are test, the images without any are train, images that mix
    both are dropped (no family on both sides; see :func:`family_split`); ``all``: every image in test (and
    train)."""
    if split not in SPLITS:
        raise RanetError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise RanetError(f"the split seed must be an integer >= 0, got {seed!r}")
    if split == "all":
        return list(entries), list(entries)
    if split == "family":
        train, test, _ = family_split(entries, holdout_families)
        return train, test
    rng = np.random.default_rng(seed)
    if split == "image":
        order = rng.permutation(len(entries))
        n_test = max(1, int(round(test_fraction * len(entries))))
        test = sorted(order[:n_test].tolist())
        train = sorted(order[n_test:].tolist())
        return [entries[i] for i in train], [entries[i] for i in test]
    if any(not e.object_ids for e in entries):
        raise RanetError("the object-wise split needs object ids: add an index.json "
                         "{'scenes': {name: {'object_ids': [...]}}} at the dataset root")
    # Images that share an object must stay together: group them (connected components over shared object
    # ids), shuffle the groups and fill the test side up to ``test_fraction`` of the images. No image is
    # dropped, and no object is on both sides. With unique objects per image this is a shuffle of images.
    parent = list(range(len(entries)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    first_seen: dict[str, int] = {}
    for i, e in enumerate(entries):
        for o in e.object_ids:
            j = first_seen.setdefault(o, i)
            parent[find(i)] = find(j)
    groups: dict[int, list[int]] = {}
    for i in range(len(entries)):
        groups.setdefault(find(i), []).append(i)
    if len(groups) < 2:
        raise RanetError(f"the object-wise split needs at least 2 groups of images without shared objects, "
                         f"found {len(groups)}")
    ordered = sorted(groups.values())
    n_target = max(1, int(round(test_fraction * len(entries))))
    test_idx: list[int] = []
    for g in rng.permutation(len(ordered)):
        if len(test_idx) >= n_target or len(test_idx) + len(ordered[g]) > len(entries) - 1:
            continue
        test_idx.extend(ordered[g])
    test_set = set(test_idx)
    train = [e for i, e in enumerate(entries) if i not in test_set]
    test = [e for i, e in enumerate(entries) if i in test_set]
    return train, test


def family_split(entries: list[Entry], holdout_families: Sequence[str]) -> tuple[list[Entry], list[Entry], int]:
    """(train, test, dropped): test has the images whose objects are all of ``holdout_families``, train the
    images with none of them; ``dropped`` counts the images that mix both. Generate the two sides as separate
    datasets (``make_dataset --families seen`` and ``--families held-out``) in sub-folders of one folder."""
    held = set(holdout_families)
    if not held:
        raise RanetError("the family split needs held-out families (--holdout-families)")
    if any(not e.families for e in entries):
        raise RanetError("the family split needs each image's object families: an index.json with 'shapes' "
                         "per scene (make_dataset writes it)")
    train = [e for e in entries if not held.intersection(e.families)]
    test = [e for e in entries if held.issuperset(e.families)]
    if not train or not test:
        raise RanetError(f"the family split of {len(entries)} images holding out {', '.join(sorted(held))} "
                         f"left {len(train)} training and {len(test)} test images; both need some")
    return train, test, len(entries) - len(train) - len(test)


# ---------------------------------------------------------------- geometry, normalisation, augmentation

def base_transform(height: int, width: int, size: int) -> np.ndarray:
    """3×3 affine: original pixels → network input (centred square crop of side min(H, W), resized)."""
    side = min(height, width)
    s = size / side
    ox, oy = (width - side) / 2, (height - side) / 2
    return np.array([[s, 0, -s * ox], [0, s, -s * oy], [0, 0, 1]], dtype=np.float64)


@dataclass(frozen=True)
class Augmentation:
    """Random similarity transforms applied around the base crop (training only)."""

    max_rotation: float = math.pi  # [rad], uniform in ±max_rotation
    zoom: tuple[float, float] = (0.85, 1.15)  # scale factor range
    max_shift: float = 0.1  # fraction of the input size
    enabled: bool = True


def augmentation_transform(size: int, rng: np.random.Generator, aug: Augmentation) -> np.ndarray:
    """3×3 affine in network-input pixels: rotate / zoom about the centre, then shift."""
    a = rng.uniform(-aug.max_rotation, aug.max_rotation)
    z = rng.uniform(*aug.zoom)
    t = rng.uniform(-aug.max_shift, aug.max_shift, size=2) * size
    c = (size - 1) / 2
    cos, sin = math.cos(a) * z, math.sin(a) * z
    # rotation counter-clockwise on screen by a (v down): u' = cos·du + sin·dv, v' = -sin·du + cos·dv
    return np.array([[cos, sin, c - cos * c - sin * c + t[0]],
                     [-sin, cos, c + sin * c - cos * c + t[1]], [0, 0, 1]])


def transform_grasp(g: Grasp2D, m: np.ndarray) -> Grasp2D:
    """A grasp mapped through a 3×3 similarity transform (angle, sizes and centre)."""
    scale = math.sqrt(abs(np.linalg.det(m[:2, :2])))
    u, v = (m @ np.array([g.center[0], g.center[1], 1.0]))[:2]
    du, dv = m[:2, :2] @ np.array([math.cos(g.angle), -math.sin(g.angle)])
    return Grasp2D((float(u), float(v)), wrap_angle(math.atan2(-dv, du)), g.width_px * scale, g.jaw_px * scale,
                   g.quality)


def warp(rgb: np.ndarray, depth: np.ndarray, m: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    mat = m[:2].astype(np.float64)
    rgb_w = cv2.warpAffine(rgb, mat, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    d_w = cv2.warpAffine(depth, mat, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return rgb_w, d_w


def normalize(rgb: np.ndarray, depth: np.ndarray, norm: Normalization) -> np.ndarray:
    """(C, S, S) float32 network input from an (S, S) crop (depth holes must already be filled): depth minus
    its mean, over ``depth_scale_m``, clipped to ±``depth_clip``; colour in [0, 1] minus each channel's mean.

    Written into one preallocated array, channel means from OpenCV (exact sums): ~10x faster than stacking
    float copies (1.3 ms at 224², the largest pre-processing cost before the network)."""
    use_d, use_rgb = norm.input in ("d", "rgbd"), norm.input in ("rgb", "rgbd")
    shape = depth.shape if use_d else rgb.shape[:2]
    out = np.empty((int(use_d) + 3 * int(use_rgb), *shape), dtype=np.float32)
    if use_d:
        d = np.asarray(depth, dtype=np.float32)
        np.subtract(d, np.float32(d.mean(dtype=np.float64)), out=out[0])
        out[0] /= np.float32(norm.depth_scale_m)
        np.clip(out[0], -norm.depth_clip, norm.depth_clip, out=out[0])
    if use_rgb:
        c = np.ascontiguousarray(rgb, dtype=np.uint8)
        means = cv2.mean(c)[:3]  # float64 per-channel means of the uint8 image
        dst = out[int(use_d):]
        for k in range(3):
            np.divide(c[..., k], np.float32(255.0), out=dst[k], dtype=np.float32)
            dst[k] -= np.float32(means[k] / 255.0)
    return out


@dataclass
class Prepared:
    x: np.ndarray  # (C, S, S) float32
    grasps: list[Grasp2D]  # in network-input pixels
    transform: np.ndarray  # 3×3, original pixels → network input
    name: str = ""
    extra: dict = field(default_factory=dict)
    negatives: list[Grasp2D] = field(default_factory=list)  # in network-input pixels


def prepare(sample: Sample, norm: Normalization, rng: np.random.Generator | None = None,
            aug: Augmentation | None = None) -> Prepared:
    """Network input and grasps for one sample; augmented only if both ``rng`` and ``aug`` are given."""
    h, w = sample.depth.shape
    m = base_transform(h, w, norm.size)
    if rng is not None and aug is not None and aug.enabled:
        m = augmentation_transform(norm.size, rng, aug) @ m
    rgb, depth = warp(sample.rgb, sample.depth, m, norm.size)
    def inside(gs):
        gs = [transform_grasp(g, m) for g in gs]
        return [g for g in gs if 0 <= g.center[0] < norm.size and 0 <= g.center[1] < norm.size]

    return Prepared(normalize(rgb, depth, norm), inside(sample.grasps), m, sample.name,
                    negatives=inside(sample.negatives))

