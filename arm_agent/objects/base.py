"""What an everyday object of the library is, and the primitives it is built from.

An object lives in its own frame: the origin is on the table plane under the
object, z up, x along its longest part. Every geom sits at z >= 0, so an
object placed with its origin on the table top rests on it. Grasp
annotations are in that frame too (see :class:`shared.messages.GraspAnnotation`):
the centre of the part a hand would hold, the axis along that part (fingers
close across it) and the part's width across the closing direction.

An object is data: a tuple of :class:`Part` (made by :func:`box`, :func:`rod`,
:func:`disk`, or the compound :func:`vessel` and :func:`polyline`), each
naming its colour in the object's palette, so a scene's colour jitter
recolours every part of one colour alike.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import mujoco
import numpy as np

from arm_agent.limits import GRIPPER_WIDTH_MAX_M
from shared.messages import GraspAnnotation

Rgba = tuple[float, float, float, float]
Palette = Mapping[str, Rgba]
Vec3 = tuple[float, float, float]

MAX_GRASP_WIDTH_M = GRIPPER_WIDTH_MAX_M  # the Franka hand's opening
MIN_MASS_KG = 0.05
MAX_MASS_KG = 0.6

# Contact on objects: condim 4 adds torsional friction, so an object held off
# its centre of mass does not spin between the pads.
_FRICTION = (0.9, 0.01, 0.0001)
_GEOM_TYPES = {"box": mujoco.mjtGeom.mjGEOM_BOX, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
               "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER}


@dataclass(frozen=True, kw_only=True)
class Part:
    """One primitive in the object frame (m, kg): placed at ``pos`` or spanning ``fromto``.

    ``mass`` 0 makes it decoration (a label, an opening, bristles): seen, never touched.
    """

    shape: str  # a key of _GEOM_TYPES
    colour: str  # a palette key
    mass: float
    size: tuple[float, float, float]  # MuJoCo's geom size for the shape
    pos: Vec3 | None = None
    fromto: tuple[float, float, float, float, float, float] | None = None

    def footprint_xy(self) -> np.ndarray:
        """Corners (4, 2) of the part's bounding rectangle on the table, object frame (m)."""
        if self.fromto is not None:
            ends = np.array([self.fromto[:2], self.fromto[3:5]])
            lo, hi = ends.min(axis=0) - self.size[0], ends.max(axis=0) + self.size[0]
        else:
            half = np.array(self.size[:2]) if self.shape == "box" else np.array([self.size[0]] * 2)
            lo, hi = np.array(self.pos[:2]) - half, np.array(self.pos[:2]) + half
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])

    def add_to(self, body: mujoco.MjsBody, rgba: Rgba) -> mujoco.MjsGeom:
        placement = {"fromto": list(self.fromto)} if self.fromto is not None else {"pos": list(self.pos)}
        geom = body.add_geom(type=_GEOM_TYPES[self.shape], rgba=list(rgba), size=list(self.size), **placement)
        geom.mass = self.mass
        if self.mass > 0.0:
            geom.condim = 4
            geom.friction = list(_FRICTION)
        else:
            geom.contype = 0
            geom.conaffinity = 0
            geom.group = 1
        return geom


@dataclass(frozen=True, kw_only=True)
class ObjectSpec:
    """One object of the library: its parts, its grasp annotations (primary first) and its colours.

    ``build(body, palette)`` adds the parts to ``body`` (an ``mujoco.MjsBody``)
    coloured from ``palette``, which has the keys of :attr:`palette`.
    """

    name: str
    description: str
    parts: tuple[Part, ...]
    grasps: tuple[GraspAnnotation, ...]
    palette: Mapping[str, Rgba] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not any(p.mass > 0.0 for p in self.parts):
            raise ValueError(f"object {self.name!r}: needs at least one part with mass (something to touch)")
        unknown = sorted({p.colour for p in self.parts} - set(self.palette))
        if unknown:
            raise ValueError(f"object {self.name!r}: parts use colours {unknown} missing from its palette "
                             f"{sorted(self.palette)}")
        if not self.grasps:
            raise ValueError(f"object {self.name!r}: needs at least one grasp annotation")
        for g in self.grasps:
            if not 0.0 < g.width_m <= MAX_GRASP_WIDTH_M:
                raise ValueError(f"object {self.name!r}: grasp {g.label!r} width {g.width_m} m "
                                 f"is outside (0, {MAX_GRASP_WIDTH_M}] (the hand's opening)")
            if abs(float(np.linalg.norm(g.axis)) - 1.0) > 1e-6:
                raise ValueError(f"object {self.name!r}: grasp {g.label!r} axis must be a unit vector")

    def footprint_xy(self) -> np.ndarray:
        """Corners (4 per part, 2) of every part's bounding rectangle on the table, object frame (m)."""
        return np.vstack([p.footprint_xy() for p in self.parts])

    @property
    def assets(self) -> dict[str, bytes]:
        """Files the object brings into the cell's spec: none, it is all primitives."""
        return {}

    def build(self, body: mujoco.MjsBody, palette: Palette) -> None:
        for part in self.parts:
            part.add_to(body, palette[part.colour])


def grasp(label: str, center: Vec3, width_m: float, axis: Vec3 = (1.0, 0.0, 0.0), *, length_m: float,
          symmetric: bool = False) -> GraspAnnotation:
    """A grasp annotation in the object frame (axis normalised); ``length_m`` the part's length along it."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    return GraspAnnotation(center=tuple(float(c) for c in center), axis=tuple(float(c) for c in a),
                           width_m=float(width_m), label=label, length_m=float(length_m), symmetric=symmetric)


def box(colour: str, *, half: Vec3, pos: Vec3, mass: float) -> Part:
    """An axis-aligned box of half-sizes ``half`` centred at ``pos``."""
    return Part(shape="box", colour=colour, mass=mass, size=half, pos=pos)


def rod(colour: str, *, radius: float, start: Vec3, end: Vec3, mass: float, kind: str = "capsule") -> Part:
    """A ``"capsule"`` (rounded ends) or ``"cylinder"`` from ``start`` to ``end``."""
    if kind not in ("capsule", "cylinder"):
        raise ValueError(f"rod kind {kind!r}: expected 'capsule' or 'cylinder'")
    return Part(shape=kind, colour=colour, mass=mass, size=(radius, 0.0, 0.0), fromto=(*start, *end))


def disk(colour: str, *, radius: float, half_height: float, pos: Vec3, mass: float) -> Part:
    """An upright cylinder centred at ``pos``."""
    return Part(shape="cylinder", colour=colour, mass=mass, size=(radius, half_height, 0.0), pos=pos)


def vessel(colour: str, inside: str, *, radius: float, height: float, wall: float, mass: float) -> tuple[Part, Part]:
    """An upright pot standing on z = 0: solid for contact, its opening drawn on top in ``inside``."""
    return (disk(colour, radius=radius, half_height=height / 2, pos=(0.0, 0.0, height / 2), mass=mass),
            disk(inside, radius=radius - wall, half_height=0.0005, pos=(0.0, 0.0, height + 0.0001), mass=0.0))


def polyline(colour: str, *, radius: float, points: tuple[Vec3, ...], mass: float) -> tuple[Part, ...]:
    """Capsules joining ``points`` in order (a bent handle), ``mass`` shared by length."""
    ends = np.asarray(points, dtype=float)
    lengths = np.linalg.norm(np.diff(ends, axis=0), axis=1)
    return tuple(rod(colour, radius=radius, start=tuple(a), end=tuple(b), mass=float(mass * n / lengths.sum()))
                 for a, b, n in zip(points[:-1], points[1:], lengths))


def jitter_palette(palette: Palette, rng: np.random.Generator, *, amount: float = 0.08) -> dict[str, Rgba]:
    """The palette with each colour's brightness and hue nudged by up to ``amount``."""
    out = {}
    for key, (r, g, b, a) in palette.items():
        scale = 1.0 + rng.uniform(-amount, amount)
        # Mostly brightness: a hue shift as large turns steel and white lavender or green.
        tint = rng.uniform(-amount / 4, amount / 4, size=3)
        rgb = np.clip(np.array([r, g, b]) * scale + tint, 0.0, 1.0)
        out[key] = (float(rgb[0]), float(rgb[1]), float(rgb[2]), float(a))
    return out
