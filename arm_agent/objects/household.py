"""Household items: cardboard box, toothpaste tube, remote control, tape measure."""

from __future__ import annotations

from arm_agent.objects.base import ObjectSpec, box, grasp


def _cardboard_box(body, c) -> None:
    box(body, half=(0.075, 0.03, 0.04), pos=(0, 0, 0.04), rgba=c["cardboard"], mass=0.2)
    box(body, half=(0.0755, 0.008, 0.0003), pos=(0, 0, 0.0801), rgba=c["tape"], mass=0.0)


CARDBOARD_BOX = ObjectSpec(
    name="cardboard box",
    description="a small taped cardboard box",
    build=_cardboard_box,
    grasps=(grasp("sides", (0.0, 0.0, 0.04), 0.06),),
    palette={"cardboard": (0.70, 0.53, 0.33, 1.0), "tape": (0.82, 0.70, 0.50, 1.0)},
)


def _toothpaste(body, c) -> None:
    box(body, half=(0.065, 0.022, 0.012), pos=(0, 0, 0.012), rgba=c["tube"], mass=0.1)
    box(body, half=(0.03, 0.0222, 0.0122), pos=(0.01, 0, 0.012), rgba=c["stripe"], mass=0.0)
    box(body, half=(0.008, 0.024, 0.003), pos=(-0.073, 0, 0.012), rgba=c["tube"], mass=0.005)
    box(body, half=(0.012, 0.013, 0.012), pos=(0.077, 0, 0.012), rgba=c["cap"], mass=0.01)


TOOTHPASTE = ObjectSpec(
    name="toothpaste tube",
    description="a toothpaste tube lying flat, white with a blue band and a white flip cap",
    build=_toothpaste,
    grasps=(grasp("tube", (0.0, 0.0, 0.012), 0.044), grasp("cap", (0.077, 0.0, 0.012), 0.026)),
    palette={"tube": (0.95, 0.95, 0.95, 1.0), "stripe": (0.15, 0.35, 0.80, 1.0), "cap": (0.92, 0.92, 0.92, 1.0)},
)


def _remote(body, c) -> None:
    box(body, half=(0.09, 0.024, 0.012), pos=(0, 0, 0.012), rgba=c["case"], mass=0.14)
    box(body, half=(0.007, 0.007, 0.0008), pos=(0.07, 0, 0.0245), rgba=c["power"], mass=0.0)
    box(body, half=(0.035, 0.016, 0.0008), pos=(0.0, 0, 0.0245), rgba=c["keys"], mass=0.0)


REMOTE = ObjectSpec(
    name="remote control",
    description="a black TV remote control with grey keys and a red power button",
    build=_remote,
    grasps=(grasp("body", (-0.02, 0.0, 0.012), 0.048),),
    palette={"case": (0.09, 0.09, 0.10, 1.0), "power": (0.85, 0.10, 0.10, 1.0), "keys": (0.55, 0.56, 0.58, 1.0)},
)


def _tape_measure(body, c) -> None:
    box(body, half=(0.035, 0.022, 0.034), pos=(0, 0, 0.034), rgba=c["case"], mass=0.22)
    box(body, half=(0.02, 0.0222, 0.02), pos=(0.0, 0, 0.036), rgba=c["badge"], mass=0.0)
    box(body, half=(0.004, 0.011, 0.003), pos=(0.038, 0, 0.006), rgba=c["tip"], mass=0.005)


TAPE_MEASURE = ObjectSpec(
    name="tape measure",
    description="a yellow tape measure standing on its base",
    build=_tape_measure,
    grasps=(grasp("case", (0.0, 0.0, 0.04), 0.044),),
    palette={"case": (0.95, 0.78, 0.10, 1.0), "badge": (0.10, 0.10, 0.10, 1.0), "tip": (0.70, 0.70, 0.72, 1.0)},
)

OBJECTS = (CARDBOARD_BOX, TOOTHPASTE, REMOTE, TAPE_MEASURE)
