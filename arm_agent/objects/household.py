"""Household items: cardboard box, toothpaste tube, remote control, tape measure."""

from __future__ import annotations

from arm_agent.objects.base import ObjectSpec, box, grasp

CARDBOARD_BOX = ObjectSpec(
    name="cardboard box",
    description="a small taped cardboard box",
    parts=(
        box("cardboard", half=(0.075, 0.03, 0.04), pos=(0, 0, 0.04), mass=0.2),
        box("tape", half=(0.0755, 0.008, 0.0003), pos=(0, 0, 0.0801), mass=0.0),
    ),
    grasps=(grasp("sides", (0.0, 0.0, 0.04), 0.06, length_m=0.15),),
    palette={"cardboard": (0.70, 0.53, 0.33, 1.0), "tape": (0.82, 0.70, 0.50, 1.0)},
)

TOOTHPASTE = ObjectSpec(
    name="toothpaste tube",
    description="a toothpaste tube lying flat, white with a blue band and a white flip cap",
    parts=(
        box("tube", half=(0.065, 0.022, 0.012), pos=(0, 0, 0.012), mass=0.1),
        box("stripe", half=(0.03, 0.0222, 0.0122), pos=(0.01, 0, 0.012), mass=0.0),
        box("tube", half=(0.008, 0.024, 0.003), pos=(-0.073, 0, 0.012), mass=0.005),
        box("cap", half=(0.012, 0.013, 0.012), pos=(0.077, 0, 0.012), mass=0.01),
    ),
    grasps=(grasp("tube", (0.0, 0.0, 0.012), 0.044, length_m=0.13), grasp("cap", (0.077, 0.0, 0.012), 0.026, length_m=0.024)),
    palette={"tube": (0.95, 0.95, 0.95, 1.0), "stripe": (0.15, 0.35, 0.80, 1.0), "cap": (0.92, 0.92, 0.92, 1.0)},
)

REMOTE = ObjectSpec(
    name="remote control",
    description="a black TV remote control with grey keys and a red power button",
    parts=(
        box("case", half=(0.09, 0.024, 0.012), pos=(0, 0, 0.012), mass=0.14),
        box("power", half=(0.007, 0.007, 0.0008), pos=(0.07, 0, 0.0245), mass=0.0),
        box("keys", half=(0.035, 0.016, 0.0008), pos=(0.0, 0, 0.0245), mass=0.0),
    ),
    grasps=(grasp("body", (-0.02, 0.0, 0.012), 0.048, length_m=0.18),),
    palette={"case": (0.09, 0.09, 0.10, 1.0), "power": (0.85, 0.10, 0.10, 1.0), "keys": (0.55, 0.56, 0.58, 1.0)},
)

TAPE_MEASURE = ObjectSpec(
    name="tape measure",
    description="a yellow tape measure standing on its base",
    parts=(
        box("case", half=(0.035, 0.022, 0.034), pos=(0, 0, 0.034), mass=0.22),
        box("badge", half=(0.02, 0.0222, 0.02), pos=(0.0, 0, 0.036), mass=0.0),
        box("tip", half=(0.004, 0.011, 0.003), pos=(0.038, 0, 0.006), mass=0.005),
    ),
    grasps=(grasp("case", (0.0, 0.0, 0.04), 0.044, length_m=0.07),),
    palette={"case": (0.95, 0.78, 0.10, 1.0), "badge": (0.10, 0.10, 0.10, 1.0), "tip": (0.70, 0.70, 0.72, 1.0)},
)

OBJECTS = (CARDBOARD_BOX, TOOTHPASTE, REMOTE, TAPE_MEASURE)
