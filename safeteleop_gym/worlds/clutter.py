"""Seeded clutter: random boxes and pillars standing on the floor of an open volume.

Settings (the ``procedural`` field of a world; every field optional but ``generator``)::

    procedural:
      generator: clutter
      boxes:                                # yawed boxes standing on the floor
        count: [6, 10]                      # an int, or [min, max] drawn uniformly (inclusive)
        half_extents: {min: [0.3, 0.3, 1.0], max: [1.5, 1.5, 2.0]}   # per axis, uniform; z = half height
        yaw: [0.0, 3.14159]                 # rad, uniform
      cylinders:                            # vertical pillars standing on the floor
        count: [8, 14]
        radius: [0.15, 0.5]                 # m, uniform
        height: [2.0, 4.0]                  # m, uniform
      min_gap: 1.5                          # m between the footprints of any two obstacles
      clear_radius: 3.0                     # m kept free around the start and the goal (in xy)
      region: {min: [x, y], max: [x, y]}    # where footprints may lie; default the bounds' xy
      max_attempts: 200                     # draws per obstacle before giving up on it

The template's own boxes and cylinders are kept. Obstacles are drawn one at a time (boxes, then
cylinders), each redrawn until its footprint (the obstacle's xy shadow) lies in ``region`` at least
``min_gap`` from the region's edges, farther than ``clear_radius`` from the start and the goal, and
at least ``min_gap`` from every obstacle already placed whose height range overlaps its own. After
``max_attempts`` failed draws that obstacle is skipped, so ``count`` is an upper bound in a crowded
region; the result stays a function of the seed alone.

Reachability: every generated obstacle is a vertical prism from the floor, and footprints are
convex and pairwise at least ``min_gap`` apart, also from the region's edges. Inflating each by the
vehicle's radius ``r < min_gap / 2`` keeps them disjoint and off the edges, and the complement of
disjoint convex sets inside a rectangle is connected: at the start's height a vehicle of diameter
below ``min_gap`` can fly from start to goal (when the template's own obstacles do not block it).
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.worlds import _checks as ck
from safeteleop_gym.worlds.registry import register_generator
from safeteleop_gym.worlds.world import Box, Cylinder, World

DEFAULTS: dict[str, Any] = {
    "generator": "clutter",
    "boxes": {
        "count": [0, 0],
        "half_extents": {"min": [0.3, 0.3, 1.0], "max": [1.5, 1.5, 2.0]},
        "yaw": [0.0, math.pi],
    },
    "cylinders": {"count": [0, 0], "radius": [0.15, 0.5], "height": [2.0, 4.0]},
    "min_gap": 1.5,
    "clear_radius": 3.0,
    "region": None,
    "max_attempts": 200,
}
MAX_COUNT = 1000


def normalize_settings(value: Any, path: str, world: World) -> dict[str, Any]:
    """Validate clutter settings and fill in the defaults; the result is plain JSON-able data.

    ``world`` (the template without its settings) supplies the bounds that ``region`` must lie in.
    """
    d = ck.fields(value, path, tuple(DEFAULTS), required=("generator",))
    out = copy.deepcopy(DEFAULTS)

    p = ck.join(path, "boxes")
    if d.get("boxes") is not None:
        b = ck.fields(d["boxes"], p, tuple(DEFAULTS["boxes"]))
        if "count" in b:
            out["boxes"]["count"] = ck.int_range(b["count"], f"{p}.count", maximum=MAX_COUNT)
        if "half_extents" in b:
            he = ck.fields(b["half_extents"], f"{p}.half_extents", ("min", "max"), required=("min", "max"))
            lo = ck.vector(he["min"], f"{p}.half_extents.min", positive=True)
            hi = ck.vector(he["max"], f"{p}.half_extents.max", positive=True)
            if not np.all(lo <= hi):
                raise ConfigError(
                    f"{p}.half_extents: min must not exceed max, got min {ck.fmt(lo)} max {ck.fmt(hi)}"
                )
            out["boxes"]["half_extents"] = {"min": lo.tolist(), "max": hi.tolist()}
        if "yaw" in b:
            out["boxes"]["yaw"] = ck.interval(b["yaw"], f"{p}.yaw")

    p = ck.join(path, "cylinders")
    if d.get("cylinders") is not None:
        c = ck.fields(d["cylinders"], p, tuple(DEFAULTS["cylinders"]))
        if "count" in c:
            out["cylinders"]["count"] = ck.int_range(c["count"], f"{p}.count", maximum=MAX_COUNT)
        for key in ("radius", "height"):
            if key in c:
                out["cylinders"][key] = ck.interval(c[key], f"{p}.{key}", positive=True)

    for key in ("min_gap", "clear_radius"):
        if key in d:
            out[key] = ck.number(d[key], ck.join(path, key), nonnegative=True)
    if "max_attempts" in d:
        out["max_attempts"] = ck.integer(
            d["max_attempts"], ck.join(path, "max_attempts"), minimum=1, maximum=100_000
        )

    p = ck.join(path, "region")
    if d.get("region") is not None:
        r = ck.fields(d["region"], p, ("min", "max"), required=("min", "max"))
        lo = ck.vector(r["min"], f"{p}.min", 2)
        hi = ck.vector(r["max"], f"{p}.max", 2)
        if not np.all(lo < hi):
            raise ConfigError(
                f"{p}: min must be below max on both axes, got min {ck.fmt(lo)} max {ck.fmt(hi)}"
            )
        if np.any(lo < world.bounds_min[:2]) or np.any(hi > world.bounds_max[:2]):
            raise ConfigError(
                f"{p}: {ck.fmt(lo)}..{ck.fmt(hi)} lies outside the bounds' xy "
                f"{ck.fmt(world.bounds_min[:2])}..{ck.fmt(world.bounds_max[:2])}"
            )
        out["region"] = {"min": lo.tolist(), "max": hi.tolist()}
    return out


# --- 2D footprints -------------------------------------------------------------------------------
# A footprint is (kind, centre (2,), size, c, s): kind "rect" with half sizes (2,) and yaw cosine/sine,
# or "disk" with radius; plus its height range (zlo, zhi).


def _rect_corners(center: np.ndarray, half: np.ndarray, c: float, s: float) -> np.ndarray:
    u = np.array([c, s]) * half[0]
    v = np.array([-s, c]) * half[1]
    return np.array([center + u + v, center - u + v, center - u - v, center + u - v])


def _point_rect(p: np.ndarray, center: np.ndarray, half: np.ndarray, c: float, s: float) -> float:
    """Distance from 2D points p (k, 2) to a yawed rectangle (0 inside); returns the minimum."""
    d = p - center
    lx = np.abs(c * d[..., 0] + s * d[..., 1]) - half[0]
    ly = np.abs(-s * d[..., 0] + c * d[..., 1]) - half[1]
    return float(np.min(np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0))))


def _rects_overlap(a, b) -> bool:
    """Separating-axis test of two yawed rectangles (touching counts as overlap)."""
    ca, cb = _rect_corners(*a), _rect_corners(*b)
    for c, s in ((a[2], a[3]), (b[2], b[3])):
        for axis in (np.array([c, s]), np.array([-s, c])):
            pa, pb = ca @ axis, cb @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def _footprint_distance(f, g) -> float:
    """Distance between two footprints (0 when they overlap)."""
    (kf, cf, sf, xf, yf), (kg, cg, sg, xg, yg) = f, g
    if kf == "disk" and kg == "disk":
        return max(float(np.hypot(*(cf - cg))) - sf - sg, 0.0)
    if kf == "disk" or kg == "disk":
        (_, cd, r, _, _), (_, cr, half, c, s) = (f, g) if kf == "disk" else (g, f)
        return max(_point_rect(cd, cr, half, c, s) - r, 0.0)
    a, b = (cf, sf, xf, yf), (cg, sg, xg, yg)
    if _rects_overlap(a, b):
        return 0.0
    # Disjoint convex polygons: the closest pair has a vertex of one of them.
    return min(_point_rect(_rect_corners(*a), *b), _point_rect(_rect_corners(*b), *a))


def _point_distance(p: np.ndarray, f) -> float:
    kind, center, size, c, s = f
    if kind == "disk":
        return max(float(np.hypot(*(p - center))) - size, 0.0)
    return _point_rect(p, center, size, c, s)


def _extent(f) -> tuple[np.ndarray, np.ndarray]:
    kind, center, size, c, s = f
    if kind == "disk":
        return center - size, center + size
    r = np.array([abs(c) * size[0] + abs(s) * size[1], abs(s) * size[0] + abs(c) * size[1]])
    return center - r, center + r


def _box_footprint(b: Box):
    return ("rect", b.center[:2].copy(), b.half_extents[:2].copy(), math.cos(b.yaw), math.sin(b.yaw)), (
        b.center[2] - b.half_extents[2],
        b.center[2] + b.half_extents[2],
    )


def _cylinder_footprint(c: Cylinder):
    return ("disk", c.center[:2].copy(), c.radius, 1.0, 0.0), (
        c.center[2] - c.height / 2,
        c.center[2] + c.height / 2,
    )


def realize_clutter(template: World, seed: int | np.random.Generator) -> World:
    """Draw the clutter of ``template`` from ``np.random.default_rng(seed)`` (see the module docstring)."""
    if isinstance(seed, np.random.Generator):
        rng = seed
    elif isinstance(seed, int | np.integer) and not isinstance(seed, bool) and seed >= 0:
        rng = np.random.default_rng(int(seed))
    else:
        raise ValueError(f"seed: must be a non-negative integer or a numpy Generator, got {seed!r}")
    cfg = template.procedural
    assert cfg is not None and cfg["generator"] == "clutter"

    gap, clear = cfg["min_gap"], cfg["clear_radius"]
    region = cfg["region"] or {
        "min": template.bounds_min[:2].tolist(),
        "max": template.bounds_max[:2].tolist(),
    }
    rlo, rhi = np.array(region["min"]), np.array(region["max"])
    keep_clear = [template.start.position[:2]] + ([template.goal.position[:2]] if template.goal else [])
    floor = template.floor_z
    placed = [_box_footprint(b) for b in template.boxes] + [
        _cylinder_footprint(c) for c in template.cylinders
    ]

    def fits(fp, zr) -> bool:
        lo, hi = _extent(fp)
        if np.any(lo < rlo + gap) or np.any(hi > rhi - gap):
            return False
        if any(_point_distance(p, fp) <= clear for p in keep_clear):
            return False
        for other, ozr in placed:
            if zr[0] < ozr[1] and ozr[0] < zr[1] and _footprint_distance(fp, other) < gap:
                return False
        return True

    cb, cc = cfg["boxes"], cfg["cylinders"]
    n_boxes = int(rng.integers(cb["count"][0], cb["count"][1] + 1))
    n_cylinders = int(rng.integers(cc["count"][0], cc["count"][1] + 1))
    he_lo, he_hi = np.array(cb["half_extents"]["min"]), np.array(cb["half_extents"]["max"])

    boxes: list[Box] = []
    for _ in range(n_boxes):
        for _ in range(cfg["max_attempts"]):
            he = rng.uniform(he_lo, he_hi)
            yaw = float(rng.uniform(*cb["yaw"]))
            xy = rng.uniform(rlo, rhi)
            box = Box(center=[xy[0], xy[1], floor + he[2]], half_extents=he, yaw=yaw)
            fp, zr = _box_footprint(box)
            if fits(fp, zr):
                boxes.append(box)
                placed.append((fp, zr))
                break

    cylinders: list[Cylinder] = []
    for _ in range(n_cylinders):
        for _ in range(cfg["max_attempts"]):
            r = float(rng.uniform(*cc["radius"]))
            h = float(rng.uniform(*cc["height"]))
            xy = rng.uniform(rlo, rhi)
            cyl = Cylinder(center=[xy[0], xy[1], floor + h / 2], radius=r, height=h)
            fp, zr = _cylinder_footprint(cyl)
            if fits(fp, zr):
                cylinders.append(cyl)
                placed.append((fp, zr))
                break

    return World(
        name=template.name,
        bounds_min=template.bounds_min,
        bounds_max=template.bounds_max,
        boxes=template.boxes + tuple(boxes),
        cylinders=template.cylinders + tuple(cylinders),
        start=template.start,
        goal=template.goal,
        procedural=None,
    )


register_generator("clutter", realize_clutter, normalize_settings, "seeded random boxes and pillars")
