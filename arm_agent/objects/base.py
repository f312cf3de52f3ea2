"""What an everyday object of the library is, and the primitives it is built from.

An object lives in its own frame: the origin is on the table plane under the
object, z up, x along its longest part. Every geom sits at z >= 0, so an
object placed with its origin on the table top rests on it. Grasp
annotations are in that frame too (see :class:`shared.messages.GraspAnnotation`):
the centre of the part a hand would hold, the axis along that part (fingers
close across it) and the part's width across the closing direction.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import mujoco
import numpy as np

from shared.messages import GraspAnnotation

Rgba = tuple[float, float, float, float]
Palette = Mapping[str, Rgba]

MAX_GRASP_WIDTH_M = 0.08  # the Franka hand's opening
MIN_MASS_KG = 0.05
MAX_MASS_KG = 0.6

# Contact on objects: condim 4 adds torsional friction, so an object held off
# its centre of mass does not spin between the pads.
_FRICTION = (0.9, 0.01, 0.0001)


@dataclass(frozen=True, kw_only=True)
class ObjectSpec:
    """One object of the library.

    ``build(body, palette)`` adds the object's geoms to ``body`` (an
    ``mujoco.MjsBody``) coloured from ``palette``, which has the keys of
    :attr:`palette`. ``grasps`` lists the annotations, the primary one first.
    """

    name: str
    description: str
    build: Callable[[mujoco.MjsBody, Palette], None]
    grasps: tuple[GraspAnnotation, ...]
    palette: Mapping[str, Rgba] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.grasps:
            raise ValueError(f"object {self.name!r}: needs at least one grasp annotation")
        for grasp in self.grasps:
            if not 0.0 < grasp.width_m <= MAX_GRASP_WIDTH_M:
                raise ValueError(f"object {self.name!r}: grasp {grasp.label!r} width {grasp.width_m} m "
                                 f"is outside (0, {MAX_GRASP_WIDTH_M}] (the hand's opening)")
            if abs(float(np.linalg.norm(grasp.axis)) - 1.0) > 1e-6:
                raise ValueError(f"object {self.name!r}: grasp {grasp.label!r} axis must be a unit vector")


def grasp(label: str, center: tuple[float, float, float], width_m: float,
          axis: tuple[float, float, float] = (1.0, 0.0, 0.0)) -> GraspAnnotation:
    """A grasp annotation in the object frame (axis normalised)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    return GraspAnnotation(center=tuple(float(c) for c in center), axis=tuple(float(c) for c in a),
                           width_m=float(width_m), label=label)


def _geom(body: mujoco.MjsBody, gtype: mujoco.mjtGeom, *, rgba: Rgba, mass: float, **attrs) -> mujoco.MjsGeom:
    geom = body.add_geom(type=gtype, rgba=list(rgba), **attrs)
    if mass > 0.0:
        geom.mass = mass
        geom.condim = 4
        geom.friction = list(_FRICTION)
    else:
        # Mass-less geoms are decoration (labels, openings): seen, never touched.
        geom.contype = 0
        geom.conaffinity = 0
        geom.mass = 0.0
        geom.group = 1
    return geom


def box(body: mujoco.MjsBody, *, half: tuple[float, float, float], pos: tuple[float, float, float],
        rgba: Rgba, mass: float) -> mujoco.MjsGeom:
    """An axis-aligned box of half-sizes ``half`` at ``pos`` (object frame); ``mass`` 0 = visual only."""
    return _geom(body, mujoco.mjtGeom.mjGEOM_BOX, rgba=rgba, mass=mass, size=list(half), pos=list(pos))


def rod(body: mujoco.MjsBody, kind: str, *, radius: float, start: tuple[float, float, float],
        end: tuple[float, float, float], rgba: Rgba, mass: float) -> mujoco.MjsGeom:
    """A ``"capsule"`` or ``"cylinder"`` from ``start`` to ``end``; ``mass`` 0 = visual only."""
    gtype = {"capsule": mujoco.mjtGeom.mjGEOM_CAPSULE, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER}[kind]
    return _geom(body, gtype, rgba=rgba, mass=mass, size=[radius, 0.0, 0.0], fromto=[*start, *end])


def disk(body: mujoco.MjsBody, *, radius: float, half_height: float, pos: tuple[float, float, float],
         rgba: Rgba, mass: float) -> mujoco.MjsGeom:
    """An upright cylinder centred at ``pos``; ``mass`` 0 = visual only."""
    return _geom(body, mujoco.mjtGeom.mjGEOM_CYLINDER, rgba=rgba, mass=mass,
                 size=[radius, half_height, 0.0], pos=list(pos))


def ellipsoid(body: mujoco.MjsBody, *, radii: tuple[float, float, float], pos: tuple[float, float, float],
              rgba: Rgba, mass: float) -> mujoco.MjsGeom:
    """An ellipsoid centred at ``pos``; ``mass`` 0 = visual only."""
    return _geom(body, mujoco.mjtGeom.mjGEOM_ELLIPSOID, rgba=rgba, mass=mass, size=list(radii), pos=list(pos))


def jitter_palette(palette: Palette, rng: np.random.Generator, *, amount: float = 0.08) -> dict[str, Rgba]:
    """The palette with each colour's brightness and hue nudged by up to ``amount``."""
    out = {}
    for key, (r, g, b, a) in palette.items():
        scale = 1.0 + rng.uniform(-amount, amount)
        tint = rng.uniform(-amount / 2, amount / 2, size=3)
        rgb = np.clip(np.array([r, g, b]) * scale + tint, 0.0, 1.0)
        out[key] = (float(rgb[0]), float(rgb[1]), float(rgb[2]), float(a))
    return out
