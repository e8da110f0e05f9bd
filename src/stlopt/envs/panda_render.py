"""Offscreen pictures of the Panda: the arm, the specification's regions and a path.

A region is drawn as a translucent box. One that bounds x and y but not z is a thin
slab at the task plane's height (the paper task's regions: the gripper moves in that
plane). One that also bounds z is drawn over its z extent, so a 3-D task shows the
space it constrains: an upper bound alone (``z < 0.38``) reaches down to the floor, a
lower bound alone up to ``_CEILING``. Regions to avoid are red; the others take the
green, orange and purple of the reports in turn. The camera looks down steeply on a
planar task (the plane's regions side by side) and from the side, low, when some
region has a z extent (its height visible, the arm beside it rather than in front).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .panda_model import PandaUnavailable

__all__ = ["render_scene", "region_box", "scene_items"]

_COLORS = [(0.2, 0.7, 0.3, 0.6), (1.0, 0.55, 0.1, 0.6), (0.55, 0.3, 0.8, 0.6)]
_AVOID = (0.85, 0.15, 0.15, 0.45)
_STAY = (0.35, 0.35, 0.35, 1.0)  # the edges of an arena to stay in: never filled
_SLAB = 0.004  # half thickness of a region without z extent, m
_CEILING = 1.0  # top of a region bounded below in z only, m
# (lookat, distance, azimuth, elevation) for planar and for 3-D regions
_CAMERA_PLANAR = ((0.45, 0.0, 0.30), 1.45, 200.0, -52.0)
_CAMERA_3D = ((0.55, 0.0, 0.28), 1.4, 90.0, -18.0)


def region_box(box: dict[str, tuple[float, float]], plane_height: float
               ) -> tuple[list[float], list[float]] | None:
    """(half sizes, centre) of the box drawn for a region, or None when it does not
    bound both x and y."""
    if not all(c in box and all(math.isfinite(v) for v in box[c]) for c in "xy"):
        return None
    (x0, x1), (y0, y1) = box["x"], box["y"]
    z0, z1 = box.get("z", (-math.inf, math.inf))
    if math.isfinite(z0) or math.isfinite(z1):
        z0 = z0 if math.isfinite(z0) else 0.0
        z1 = z1 if math.isfinite(z1) else max(_CEILING, z0 + 2 * _SLAB)
        half_z, mid_z = max((z1 - z0) / 2, _SLAB), (z0 + z1) / 2
    else:
        half_z, mid_z = _SLAB, plane_height
    return [(x1 - x0) / 2, (y1 - y0) / 2, half_z], [(x0 + x1) / 2, (y0 + y1) / 2, mid_z]


def render_scene(model: Any, qpos: np.ndarray, path_xyz: np.ndarray, out: Path, *,
                 formula: Any, plane_height: float, width: int, height: int) -> Path:
    """Render the arm at ``qpos`` with the regions of ``formula`` and the path
    ``path_xyz`` (3 x T) to the PNG ``out``."""
    import mujoco

    from ..tasks.regions import regions

    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # no GL context: say how to get one
        raise PandaUnavailable(
            f"offscreen rendering failed ({exc}); install Debian's libegl1 and "
            "libgl1-mesa-dri, or libosmesa6 with MUJOCO_GL=osmesa") from None
    items, tall = scene_items(regions(formula) if formula is not None else [], plane_height)
    cam = mujoco.MjvCamera()
    lookat, cam.distance, cam.azimuth, cam.elevation = _CAMERA_3D if tall else _CAMERA_PLANAR
    cam.lookat[:] = lookat
    renderer.update_scene(data, camera=cam)
    scene = renderer.scene
    for kind, a, b, color in items:
        if kind == "edge":
            _add_segment(scene, np.asarray(a), np.asarray(b), color)
        else:
            geom = mujoco.mjtGeom.mjGEOM_BOX if kind == "box" else mujoco.mjtGeom.mjGEOM_CYLINDER
            _add_geom(scene, geom, a, b, color)
    step = max(1, path_xyz.shape[1] // 400)
    pts = path_xyz[:, ::step]
    for a, b in zip(pts.T[:-1], pts.T[1:], strict=True):
        _add_segment(scene, a, b, (0.1, 0.3, 0.9, 1.0))
    img = renderer.render()
    renderer.close()
    _write_png(img, out)
    return out


def scene_items(regs: Any, plane_height: float
                ) -> tuple[list[tuple[str, list[float], list[float], tuple[float, ...]]], bool]:
    """What the picture draws for each region, and whether any has a height (the side
    camera): a target a translucent box in its own colour, a region to avoid a red
    one, an arena to stay inside only its edges, so that it neither reads as a target
    nor hides the targets inside it; a round region (``Region.disc`` in x and y) is a
    cylinder. Items: ("box", half sizes, centre, rgba), ("cylinder", (radius, half
    height, 0), centre, rgba) or ("edge", from, to, rgba)."""
    items: list[tuple[str, list[float], list[float], tuple[float, ...]]] = []
    shown, tall = 0, False
    for reg in regs:
        box = region_box(reg.box, plane_height)
        if box is None:
            continue
        tall = tall or "z" in reg.box
        half, mid = box
        if reg.disc is not None and reg.disc[:2] == ("x", "y") and not reg.stay:
            size = [reg.disc[4], half[2], 0.0]
            color = _AVOID if reg.avoid else _COLORS[shown % len(_COLORS)]
            items.append(("cylinder", size, mid, color))
            shown += 0 if reg.avoid else 1
        elif reg.stay:
            items += [("edge", a, b, _STAY) for a, b in _edges(half, mid)]
        elif reg.avoid:
            items.append(("box", half, mid, _AVOID))
        else:
            items.append(("box", half, mid, _COLORS[shown % len(_COLORS)]))
            shown += 1
    return items, tall


def _edges(half: list[float], mid: list[float]) -> list[tuple[list[float], list[float]]]:
    """The 12 edges of a box (the 4 of its top face where it is a flat slab)."""
    lo = [m - h for m, h in zip(mid, half, strict=True)]
    hi = [m + h for m, h in zip(mid, half, strict=True)]
    zs = (hi[2],) if half[2] <= _SLAB else (lo[2], hi[2])
    out = []
    for z in zs:
        corners = [[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z], [lo[0], hi[1], z]]
        out += list(zip(corners, corners[1:] + corners[:1], strict=True))
    if len(zs) == 2:
        out += [([x, y, lo[2]], [x, y, hi[2]]) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]
    return out


def _add_geom(scene: Any, kind: Any, size: list[float], pos: list[float],
              rgba: tuple[float, ...]) -> None:
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], kind, np.asarray(size, dtype=float),
                        np.asarray(pos, dtype=float), np.eye(3).ravel(),
                        np.asarray(rgba, dtype=np.float32))
    scene.ngeom += 1


def _add_segment(scene: Any, a: np.ndarray, b: np.ndarray, rgba: tuple[float, ...]) -> None:
    import mujoco

    if scene.ngeom >= scene.maxgeom or np.linalg.norm(b - a) < 1e-9:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                        np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.004, a, b)
    scene.ngeom += 1


def _write_png(img: np.ndarray, path: Path) -> None:
    """RGB uint8 to PNG with the standard library (no imaging dependency)."""
    import struct
    import zlib

    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[i].tobytes() for i in range(h))

    def chunk(tag: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + tag + body
                + struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF))

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    path.write_bytes(png)
