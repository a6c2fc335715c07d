"""A world's static geometry in PyBullet: ray casts, clearance and contacts, and rendering.

PyBullet holds geometry only; the vehicle's dynamics are integrated elsewhere (numba), so the
simulation is never stepped. Each :class:`PyBulletWorld` owns one PyBullet client (DIRECT, or the
GUI for ``render_mode="human"``), so several can live in one process. The client is released by
:meth:`PyBulletWorld.close`, or by a finalizer when the object is garbage-collected unclosed (an
env dropped without ``close()``): a PyBullet client holds some 30 MB that Python cannot see.

Bodies: all boxes and cylinders of a world are merged into *one* static compound body (Bullet
keeps a bounding-volume tree over the children, so a query touches only nearby shapes), and the
floor (``bounds_min[2]``) is a plane. They are built when a world is loaded and kept while later
worlds have the same :attr:`World.geometry_key`; a procedural world that realizes differently
is rebuilt from a clean ``resetSimulation`` (which frees the old shapes).

Queries:

* :meth:`cast` — one ``rayTestBatch`` for every ray of the frame (sonars and altimeter);
* :meth:`closest` — ``getClosestPoints`` of a sphere shape (the hull) placed at a point, against
  the obstacle body. PyBullet reports no *contacts* between two static bodies, and the hull is
  not a body at all here: ``getClosestPoints`` answers regardless. The floor is a half-space, so
  its distance is exact arithmetic.
"""

from __future__ import annotations

import ctypes
import importlib
import math
import os
import sys
import weakref
from types import ModuleType

import numpy as np

from safeteleop_gym.errors import BackendError
from safeteleop_gym.worlds.world import World


def _import_quietly(name: str) -> ModuleType:
    """Import ``name`` with the process's stdout and stderr closed: pybullet's C code prints its
    build time on import, into every process that flies (benchmark workers included).

    C streams are flushed (``fflush``) while they still point to ``/dev/null``, so the banner
    cannot surface later from a buffer. An import error is raised as usual, after the streams
    are back.
    """
    streams = []
    for stream in (sys.stdout, sys.stderr):
        try:
            streams.append(stream.fileno())
            stream.flush()
        except (AttributeError, OSError, ValueError):  # no real file behind it (captured)
            pass
    saved = [os.dup(fd) for fd in streams]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in streams:
            os.dup2(devnull, fd)
        try:
            return importlib.import_module(name)
        finally:
            try:
                ctypes.CDLL(None).fflush(None)
            except (OSError, AttributeError):  # no C library to flush through (not POSIX)
                pass
    finally:
        for fd, copy in zip(streams, saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


p = _import_quietly("pybullet")

WALL_RGBA = (0.72, 0.72, 0.75, 1.0)
PILLAR_RGBA = (0.55, 0.42, 0.30, 1.0)
FLOOR_RGBA = (0.42, 0.48, 0.40, 1.0)
GOAL_RGBA = (0.10, 0.85, 0.20, 1.0)
BODY_RGBA = (0.15, 0.15, 0.18, 1.0)
ROTOR_RGBA = (0.25, 0.45, 0.85, 1.0)
NOSE_RGBA = (0.90, 0.15, 0.10, 1.0)
SHAPE_CHUNK = 16
"""Most shapes per body: PyBullet keeps only the first 16 children of a compound collision shape,
and its ``createVisualShapeArray`` segfaults beyond 16."""


def _disconnect(cid: int) -> None:
    try:
        p.disconnect(physicsClientId=cid)
    except p.error:  # already gone (e.g. the GUI window was closed)
        pass


def _quat_xyzw(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def has_display() -> bool:
    """Whether the PyBullet GUI can open here (Linux needs an X server: ``DISPLAY`` set)."""
    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY"))


class PyBulletWorld:
    """One PyBullet client holding a world's obstacles and floor.

    Parameters
    ----------
    hull_radius : float
        Radius of the vehicle's collision sphere, m.
    gui : bool
        Connect the PyBullet GUI instead of a headless DIRECT client.
    visual : bool
        Give bodies visual shapes (needed to render; costs a little when building).
    """

    def __init__(self, hull_radius: float, *, gui: bool = False, visual: bool = False) -> None:
        self.hull_radius = float(hull_radius)
        self.gui = gui
        self.visual = visual or gui
        if gui and not has_display():
            # PyBullet's GUI calls exit() when it cannot reach an X server: refuse before that.
            raise BackendError("render_mode='human': no display (DISPLAY is unset); use 'rgb_array' headless")
        mode = p.GUI if gui else p.DIRECT
        cid = p.connect(mode)
        if cid < 0:
            raise BackendError(
                "render_mode='human': could not open the PyBullet GUI "
                "(only one per process, and it needs a display)"
            )
        self._cid = cid
        # Holds no reference to self, so an unclosed world can still be collected (and disconnected).
        self._release = weakref.finalize(self, _disconnect, cid)
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=cid)
        self._key: str | None = None
        self.world: World | None = None
        self.builds = 0
        """How many times bodies were built (a test of "same world, no rebuild")."""
        self._obstacles: list[int] = []
        self._hull_shape = -1
        self._vehicle = -1
        self._goal = -1
        self.floor_z = 0.0

    # --- building ------------------------------------------------------------------------------

    def load(self, world: World) -> bool:
        """Make ``world`` the current one; returns whether bodies were (re)built.

        Bodies are kept when ``world.geometry_key`` equals the current world's, so resetting into
        the same world costs nothing.
        """
        self.world = world
        if world.geometry_key == self._key:
            self._place_goal()
            return False
        cid = self._cid
        p.resetSimulation(physicsClientId=cid)
        self._vehicle = -1
        self._goal = -1
        self.floor_z = world.floor_z
        self._build_floor(world)
        self._obstacles = self._build_obstacles(world)
        self._hull_shape = p.createCollisionShape(p.GEOM_SPHERE, radius=self.hull_radius, physicsClientId=cid)
        self._key = world.geometry_key
        self.builds += 1
        self._place_goal()
        return True

    def _build_floor(self, world: World) -> None:
        cid = self._cid
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        vis = -1
        if self.visual:
            # Plane shapes have no default visual in TinyRenderer: draw a thin box over the bounds.
            half = 0.5 * (world.bounds_max - world.bounds_min) + np.array([20.0, 20.0, 0.0])
            vis = p.createVisualShape(
                p.GEOM_BOX,
                halfExtents=[half[0], half[1], 0.01],
                visualFramePosition=[0.0, 0.0, -0.01],
                rgbaColor=FLOOR_RGBA,
                physicsClientId=cid,
            )
        center = 0.5 * (world.bounds_min + world.bounds_max)
        p.createMultiBody(
            0, plane, vis, basePosition=[center[0], center[1], world.floor_z], physicsClientId=cid
        )

    def _build_obstacles(self, world: World) -> list[int]:
        """Static bodies holding the obstacles, at most ``SHAPE_CHUNK`` shapes each.

        PyBullet keeps only the first 16 children of a compound collision shape (and its visual
        arrays crash beyond 16), so one body per chunk: with more, the rest would be invisible to
        the rays and the contacts.
        """
        n = len(world.boxes) + len(world.cylinders)
        types, half, radii, lengths, pos, orn, rgba = [], [], [], [], [], [], []
        for b in world.boxes:
            types.append(p.GEOM_BOX)
            half.append(b.half_extents.tolist())
            radii.append(0.0)
            lengths.append(0.0)
            pos.append(b.center.tolist())
            orn.append(_quat_xyzw(b.yaw))
            rgba.append(WALL_RGBA)
        for c in world.cylinders:
            types.append(p.GEOM_CYLINDER)  # PyBullet cylinders stand along z, centred
            half.append([0.0, 0.0, 0.0])
            radii.append(c.radius)
            lengths.append(c.height)
            pos.append(c.center.tolist())
            orn.append((0.0, 0.0, 0.0, 1.0))
            rgba.append(PILLAR_RGBA)
        cid = self._cid
        # A body without a visual shape is drawn from its collision shapes (in grey), which would
        # fight with the coloured visuals below: give it an invisible speck instead.
        hidden = -1
        if self.visual:
            hidden = p.createVisualShape(
                p.GEOM_SPHERE, radius=1e-4, rgbaColor=(0, 0, 0, 0), physicsClientId=cid
            )
        bodies = []
        for i in range(0, n, SHAPE_CHUNK):
            j = slice(i, i + SHAPE_CHUNK)
            col = p.createCollisionShapeArray(
                shapeTypes=types[j],
                halfExtents=half[j],
                radii=radii[j],
                lengths=lengths[j],
                collisionFramePositions=pos[j],
                collisionFrameOrientations=orn[j],
                physicsClientId=cid,
            )
            bodies.append(p.createMultiBody(0, col, hidden, physicsClientId=cid))
            if self.visual:  # visual-only bodies (no collision shape: rays pass)
                vis = p.createVisualShapeArray(
                    shapeTypes=types[j],
                    halfExtents=half[j],
                    radii=radii[j],
                    lengths=lengths[j],
                    rgbaColors=rgba[j],
                    visualFramePositions=pos[j],
                    visualFrameOrientations=orn[j],
                    physicsClientId=cid,
                )
                p.createMultiBody(0, -1, vis, physicsClientId=cid)
        return bodies

    def _place_goal(self) -> None:
        if not self.visual or self.world is None:
            return
        goal = self.world.goal
        cid = self._cid
        if goal is None:
            if self._goal >= 0:
                p.removeBody(self._goal, physicsClientId=cid)
                self._goal = -1
            return
        if self._goal < 0:
            vis = p.createVisualShape(p.GEOM_SPHERE, radius=0.25, rgbaColor=GOAL_RGBA, physicsClientId=cid)
            self._goal = p.createMultiBody(0, -1, vis, physicsClientId=cid)  # visual only: rays pass
        p.resetBasePositionAndOrientation(
            self._goal, goal.position.tolist(), (0, 0, 0, 1), physicsClientId=cid
        )

    # --- queries -------------------------------------------------------------------------------

    def cast(self, starts: np.ndarray, ends: np.ndarray, normals: bool = False):
        """Cast rays from ``starts`` to ``ends`` (R, 3) in one ``rayTestBatch``.

        Returns
        -------
        fraction : ndarray (R,)
            Hit point at ``start + fraction (end - start)``; 1.0 (and no hit) where nothing was hit.
        normal : ndarray (R, 3) or None
            World-frame surface normal at each hit (zeros where none), when ``normals``.
        """
        res = p.rayTestBatch(starts, ends, physicsClientId=self._cid)
        fraction = np.fromiter([r[2] for r in res], dtype=np.float64, count=len(res))
        if not normals:
            return fraction, None
        return fraction, np.array([r[4] for r in res], dtype=np.float64).reshape(-1, 3)

    def closest(
        self, position: np.ndarray, max_distance: float, *, floor: bool = True
    ) -> tuple[float, list[tuple[np.ndarray, float]]]:
        """Hull clearance at ``position`` and the contacts to resolve.

        Parameters
        ----------
        position : ndarray (3,)
            Centre of the hull sphere, world frame, m.
        max_distance : float
            Obstacles farther than this (hull surface to obstacle, m) are not looked at.
        floor : bool
            Count the floor as an obstacle (False: a vehicle standing on its gear is not in contact).

        Returns
        -------
        clearance : float
            Signed distance hull-surface to the nearest obstacle or the floor, m (negative:
            penetration); ``inf`` when nothing lies within ``max_distance``.
        near : list of (normal (3,), distance)
            Every obstacle or floor within ``max_distance``: the unit normal pointing from it
            towards the hull, and the signed distance.
        """
        near: list[tuple[np.ndarray, float]] = []
        height = float(position[2]) - self.floor_z - self.hull_radius
        best = math.inf
        if floor and height < max_distance:
            near.append((np.array([0.0, 0.0, 1.0]), height))
            best = height
        for body in self._obstacles:
            pts = p.getClosestPoints(
                -1,
                body,
                max_distance,
                collisionShapeA=self._hull_shape,
                collisionShapePositionA=position,
                physicsClientId=self._cid,
            )
            for pt in pts:
                d = pt[8]
                near.append((np.asarray(pt[7], dtype=np.float64), d))  # contactNormalOnB: obstacle -> hull
                if d < best:
                    best = d
        return best, near

    # --- rendering -----------------------------------------------------------------------------

    def _ensure_vehicle(self) -> int:
        if self._vehicle >= 0:
            return self._vehicle
        cid = self._cid
        r = self.hull_radius
        d = 0.6 * r / math.sqrt(2.0)
        types = [p.GEOM_BOX] + [p.GEOM_CYLINDER] * 4 + [p.GEOM_SPHERE]
        half = [[0.35 * r, 0.12 * r, 0.04]] + [[0, 0, 0]] * 5
        radii = [0.0] + [0.4 * r] * 4 + [0.05]
        lengths = [0.0] + [0.01] * 4 + [0.0]
        pos = [[0, 0, 0], [d, -d, 0.03], [-d, d, 0.03], [d, d, 0.03], [-d, -d, 0.03], [0.4 * r, 0, 0.02]]
        rgba = [BODY_RGBA] + [ROTOR_RGBA] * 4 + [NOSE_RGBA]
        vis = p.createVisualShapeArray(
            shapeTypes=types,
            halfExtents=half,
            radii=radii,
            lengths=lengths,
            rgbaColors=rgba,
            visualFramePositions=pos,
            physicsClientId=cid,
        )
        self._vehicle = p.createMultiBody(0, -1, vis, physicsClientId=cid)  # no collision shape: rays pass
        return self._vehicle

    def place_vehicle(self, position: np.ndarray, quaternion_wxyz: np.ndarray) -> None:
        """Move the vehicle's visual body (created on first use) to a pose."""
        w, x, y, z = (float(v) for v in quaternion_wxyz)
        p.resetBasePositionAndOrientation(
            self._ensure_vehicle(), np.asarray(position).tolist(), (x, y, z, w), physicsClientId=self._cid
        )

    def chase_camera(self, position: np.ndarray, yaw: float) -> tuple[list[float], list[float]]:
        """Eye and target (world frame) of a camera 3 m behind and 1.2 m above the vehicle.

        When a wall stands between the vehicle and that eye, the eye moves in front of it.
        """
        pos = np.asarray(position, dtype=np.float64)
        f = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        eye = pos - 3.0 * f + np.array([0.0, 0.0, 1.2])
        hit = p.rayTest(pos.tolist(), eye.tolist(), physicsClientId=self._cid)[0]
        if hit[0] >= 0:
            back = eye - pos
            eye = pos + back * max(hit[2] - 0.1 / np.linalg.norm(back), 0.05)
        return eye.tolist(), (pos + 1.0 * f).tolist()

    def render_rgb(
        self, position: np.ndarray, quaternion_wxyz: np.ndarray, yaw: float, width: int, height: int
    ):
        """A chase-camera image (height, width, 3) uint8 through TinyRenderer (no display needed)."""
        self.place_vehicle(position, quaternion_wxyz)
        eye, target = self.chase_camera(position, yaw)
        view = p.computeViewMatrix(eye, target, [0.0, 0.0, 1.0], physicsClientId=self._cid)
        proj = p.computeProjectionMatrixFOV(70.0, width / height, 0.05, 100.0, physicsClientId=self._cid)
        _, _, rgba, _, _ = p.getCameraImage(
            width,
            height,
            view,
            proj,
            shadow=0,
            lightDirection=[0.4, 0.3, 1.0],
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self._cid,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def show(self, position: np.ndarray, quaternion_wxyz: np.ndarray, yaw: float) -> None:
        """GUI mode: move the vehicle and point the GUI's camera at it from behind."""
        self.place_vehicle(position, quaternion_wxyz)
        p.resetDebugVisualizerCamera(
            cameraDistance=3.0,
            cameraYaw=math.degrees(yaw) - 90.0,
            cameraPitch=-20.0,
            cameraTargetPosition=np.asarray(position).tolist(),
            physicsClientId=self._cid,
        )

    def close(self) -> None:
        """Disconnect the client; calling it again is harmless."""
        if self._cid >= 0:
            self._release()
            self._cid = -1
            self._key = None
