"""The object families at a glance: a table of names, groups and sizes, and a rendered gallery."""

from __future__ import annotations

import numpy as np

from pipelines.study.errors import StudyError


def family_table() -> list[dict]:
    """One row per family: name, group, whether it is held out of training, and its size ranges."""
    from scenes.families import HOUSEHOLD_FAMILIES
    from scenes.objects import HELD_OUT_FAMILIES, SHAPES
    from scenes.random_shapes import RANDOM_FAMILIES

    rows = [{"family": s, "group": "primitive", "held_out": s in HELD_OUT_FAMILIES, "doc": "primitive shape"}
            for s in SHAPES]
    rows += [{"family": f.name, "group": f.group, "held_out": f.name in HELD_OUT_FAMILIES, "doc": f.doc}
             for f in (*HOUSEHOLD_FAMILIES.values(), *RANDOM_FAMILIES.values())]
    return rows


def render_gallery(path: str, families: tuple[str, ...], per_family: int = 2, seed: int = 0,
                   tile: int = 150, columns: int = 10) -> int:
    """Render ``per_family`` objects of each family, each alone on the table seen from 40 degrees above, into
    one PNG (tiles labelled with the family, ``columns`` tiles a row); returns the number of tiles."""
    import cv2
    import mujoco

    from scenes.objects import generate_object
    from scenes.scene import build_scene

    if per_family < 1:
        raise StudyError(f"--per-family must be >= 1, got {per_family}")
    tiles = []
    for fi, fam in enumerate(families):
        for k in range(per_family):
            rng = np.random.default_rng([seed, fi, k])
            obj = generate_object(rng, fam, name="obj0")
            scene = build_scene("single", rng, objects=[obj], base_spec=mujoco.MjSpec, settle_s=1.0)
            renderer = mujoco.Renderer(scene.model, tile, tile)
            try:
                cam = mujoco.MjvCamera()
                cam.type = mujoco.mjtCamera.mjCAMERA_FREE
                cam.lookat[:] = scene.data.xpos[scene.objects[0].body_id]
                cam.distance, cam.azimuth, cam.elevation = 0.24, 135.0 + 40.0 * k, -40.0
                renderer.update_scene(scene.data, cam)
                img = np.ascontiguousarray(renderer.render())
            finally:
                renderer.close()
            cv2.putText(img, fam, (5, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
            tiles.append(img)
    blank = np.zeros_like(tiles[0])
    tiles += [blank] * (-len(tiles) % columns)
    img = np.concatenate([np.concatenate(tiles[i:i + columns], axis=1) for i in range(0, len(tiles), columns)])
    if not cv2.imwrite(path, cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise StudyError(f"cannot write {path!r}")
    return len(families) * per_family
