"""A Panda model drawn with a mesh, laid out as MuJoCo Menagerie lays out its
files (the MJCF beside an ``assets/`` folder), for the ``--robot-mjcf`` tests:
the bundled kinematics with a cube mesh on the hand, without the TCP site and
the actuators a user's model would not have."""

from __future__ import annotations

from pathlib import Path

from arm_agent import franka

_CORNERS = [(x, y, z) for x in (-0.02, 0.02) for y in (-0.02, 0.02) for z in (0.0, 0.04)]
_FACES = [(1, 2, 4), (1, 4, 3), (5, 7, 8), (5, 8, 6), (1, 5, 6), (1, 6, 2),
          (3, 4, 8), (3, 8, 7), (1, 3, 7), (1, 7, 5), (2, 6, 8), (2, 8, 4)]


def write_mesh_panda(folder: Path) -> Path:
    """Write ``panda.xml`` and ``assets/hand.obj`` into ``folder``; returns the MJCF's path."""
    (folder / "assets").mkdir(parents=True, exist_ok=True)
    obj = "".join(f"v {x} {y} {z}\n" for x, y, z in _CORNERS) + "".join(f"f {a} {b} {c}\n" for a, b, c in _FACES)
    (folder / "assets" / "hand.obj").write_text(obj)
    spec = franka.franka_spec()
    for element in list(spec.actuators) + list(spec.tendons) + list(spec.equalities):
        spec.delete(element)
    spec.delete(spec.site(franka.TCP_SITE))
    head, rest = spec.to_xml().split("\n", 1)
    hand_open = next(line for line in rest.splitlines() if '<body name="hand"' in line)
    rest = rest.replace(hand_open, hand_open + '<geom type="mesh" mesh="hand_mesh" contype="0" conaffinity="0"/>')
    path = folder / "panda.xml"
    assets = '<compiler meshdir="assets"/><asset><mesh name="hand_mesh" file="hand.obj"/></asset>'
    path.write_text(f"{head}\n{assets}\n{rest}")
    return path
