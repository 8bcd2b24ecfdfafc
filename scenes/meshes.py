"""Small triangle-mesh helpers for :mod:`scenes.objects`: OBJ / STL parsers, convex hulls, surface sampling.

All lengths are in metres (or in the file's own unit before scaling). Parsers return ``(vertices, faces)`` with
``vertices`` a (N, 3) float64 array and ``faces`` a (M, 3) int64 array of vertex indices.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from scenes.errors import SceneError

MESH_EXTENSIONS = (".obj", ".stl")
MAX_MESH_BYTES = 100_000_000  # files above this are refused before reading (a 1M-triangle binary STL is 50 MB)
MAX_TRIANGLES = 1_000_000  # ~13 s and ~0.6 GB to load on the 2-core box; MuJoCo collides the convex hull anyway

_STL_HEADER_BYTES = 84
_STL_FACET_BYTES = 50


def read_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read an ``.obj`` or ``.stl`` (ASCII or binary) file into ``(vertices, faces)``; SceneError if unreadable."""
    path = Path(path)
    hint = "simplify it (its convex hull is what the simulation collides with) or decimate it first"
    try:
        size = path.stat().st_size
        if size > MAX_MESH_BYTES:
            raise SceneError(f"mesh file {path} is {size / 1e6:.0f} MB, more than the {MAX_MESH_BYTES / 1e6:.0f} MB "
                             f"accepted: {hint}")
        data = path.read_bytes()
    except OSError as exc:
        raise SceneError(f"cannot read mesh file {path}: {exc.strerror or exc}") from exc
    ext = path.suffix.lower()
    if ext == ".obj":
        vertices, faces = _parse_obj(data, path)
    elif ext == ".stl":
        vertices, faces = _parse_stl(data, path)
    else:
        raise SceneError(f"unsupported mesh file {path}: expected one of {', '.join(MESH_EXTENSIONS)}")
    if not np.all(np.isfinite(vertices)):
        raise SceneError(f"mesh file {path} has non-finite vertex coordinates")
    if len(faces) > MAX_TRIANGLES:
        raise SceneError(f"mesh file {path} has {len(faces):,} triangles, more than the {MAX_TRIANGLES:,} accepted: "
                         f"{hint}")
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    if len(faces) == 0:
        raise SceneError(f"mesh file {path} has only degenerate triangles")
    return vertices, faces


def _parse_obj(data: bytes, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Wavefront OBJ: ``v`` and ``f`` lines only; polygons are fan-triangulated, negative indices supported."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"mesh file {path} is not a text OBJ file (not valid UTF-8)") from exc
    vertices: list[tuple[float, float, float]] = []
    faces: list[tuple[int, int, int]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        tokens = raw.split("#", 1)[0].split()
        if not tokens:
            continue
        try:
            if tokens[0] == "v":
                x, y, z = (float(t) for t in tokens[1:4])
                vertices.append((x, y, z))
            elif tokens[0] == "f":
                idx = [_obj_index(t.split("/", 1)[0], len(vertices)) for t in tokens[1:]]
                if len(idx) < 3:
                    raise ValueError("a face needs at least 3 vertices")
                faces.extend((idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1))
        except ValueError as exc:
            raise SceneError(f"corrupt OBJ file {path}, line {lineno}: {exc}") from exc
    if len(vertices) < 4 or not faces:
        raise SceneError(f"corrupt OBJ file {path}: {len(vertices)} vertices and {len(faces)} faces found")
    return np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)


def _obj_index(token: str, n_vertices: int) -> int:
    i = int(token)
    i = i - 1 if i > 0 else n_vertices + i
    if not 0 <= i < n_vertices:
        raise ValueError(f"vertex index {token} out of range (1..{n_vertices} defined so far)")
    return i


def _parse_stl(data: bytes, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """STL: binary when the size matches the facet count in the header, else ASCII ``vertex`` lines."""
    if len(data) >= _STL_HEADER_BYTES:
        (n_facets,) = struct.unpack_from("<I", data, 80)
        if n_facets > MAX_TRIANGLES and len(data) == _STL_HEADER_BYTES + _STL_FACET_BYTES * n_facets:
            raise SceneError(f"mesh file {path} has {n_facets:,} triangles, more than the {MAX_TRIANGLES:,} "
                             "accepted: simplify or decimate it first")
        if n_facets > 0 and len(data) == _STL_HEADER_BYTES + _STL_FACET_BYTES * n_facets:
            record = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
            facets = np.frombuffer(data, dtype=record, count=n_facets, offset=_STL_HEADER_BYTES)
            return _weld(facets["v"].reshape(-1, 3).astype(np.float64))
    if not data.lstrip().lower().startswith(b"solid"):
        raise SceneError(f"corrupt STL file {path}: neither binary (size mismatch) nor ASCII ('solid' header)")
    corners: list[tuple[float, float, float]] = []
    for lineno, raw in enumerate(data.decode("ascii", errors="replace").splitlines(), start=1):
        tokens = raw.split()
        if tokens and tokens[0].lower() == "vertex":
            try:
                x, y, z = (float(t) for t in tokens[1:4])
            except ValueError as exc:
                raise SceneError(f"corrupt STL file {path}, line {lineno}: {exc}") from exc
            corners.append((x, y, z))
    if not corners or len(corners) % 3:
        raise SceneError(f"corrupt STL file {path}: {len(corners)} vertices, expected a positive multiple of 3")
    return _weld(np.asarray(corners, dtype=np.float64))


def _weld(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge identical triangle corners (STL stores three per facet) into shared vertices."""
    vertices, inverse = np.unique(corners, axis=0, return_inverse=True)
    return vertices, inverse.reshape(-1, 3).astype(np.int64)


def convex_hull(points: np.ndarray, what: str = "point set") -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Convex hull of (N, 3) points: ``(vertices, faces, volume, centroid)``, faces wound outward.

    ``centroid`` is the centre of the solid hull (its centre of mass at uniform density).
    """
    try:
        hull = ConvexHull(np.asarray(points, dtype=np.float64))
    except (QhullError, ValueError) as exc:
        raise SceneError(f"{what} is flat or degenerate: no 3-D convex hull") from exc
    used = np.unique(hull.simplices)
    remap = np.full(len(hull.points), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    vertices = hull.points[used]
    faces = remap[hull.simplices]
    tri = vertices[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normals, hull.equations[:, :3]) < 0
    faces[flip] = faces[flip][:, ::-1]
    tri = vertices[faces]
    # Signed tetrahedra from an interior point give volume and centroid of the solid.
    origin = vertices.mean(axis=0)
    vols = np.einsum("ij,ij->i", tri[:, 0] - origin, np.cross(tri[:, 1] - origin, tri[:, 2] - origin)) / 6.0
    volume = float(vols.sum())
    centroid = (vols[:, None] * (tri.sum(axis=1) + origin) / 4.0).sum(axis=0) / volume
    return vertices, faces, volume, centroid


def stable_face_normal(vertices: np.ndarray, centroid: np.ndarray) -> tuple[np.ndarray, float]:
    """Outward unit normal of the hull face nearest the centroid, and that distance [m].

    The nearest face plane of a convex body always contains the centroid's projection, so the body rests
    stably on it under gravity.
    """
    hull = ConvexHull(vertices)
    dist = -(hull.equations[:, :3] @ centroid + hull.equations[:, 3])
    k = int(np.argmin(dist))
    return hull.equations[k, :3].copy(), float(dist[k])


def sample_triangles(vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniformly distributed (by area) on the triangles of a mesh, (n, 3)."""
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if area.sum() <= 0:
        return vertices[:n].copy()
    k = rng.choice(len(faces), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    outside = u + v > 1
    u[outside], v[outside] = 1 - u[outside], 1 - v[outside]
    t = tri[k]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def min_horizontal_width(points: np.ndarray) -> float:
    """Smallest width [m] of the xy-projection of (N, 2|3) points over all yaw angles (parallel-jaw opening).

    Exact: the minimal width of a convex polygon is attained perpendicular to one of its edges.
    """
    xy = np.asarray(points, dtype=np.float64)[:, :2]
    try:
        hull = ConvexHull(xy)
    except (QhullError, ValueError):
        return 0.0  # collinear projection: zero width across the line
    poly = xy[hull.vertices]
    edges = np.roll(poly, -1, axis=0) - poly
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    proj = poly @ normals.T
    return float((proj.max(axis=0) - proj.min(axis=0)).min())


def min_face_width(hull_vertices: np.ndarray) -> float:
    """Smallest width [m] of a convex hull across its face normals (its height lying on its flattest face)."""
    normals = ConvexHull(hull_vertices).equations[:, :3]
    proj = hull_vertices @ normals.T
    return float((proj.max(axis=0) - proj.min(axis=0)).min())
