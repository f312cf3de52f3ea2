"""Kitchen objects: mug, frying pan, kitchen knife, kettle, spatula, saucepan, bottle.

Sizes are those of common products; hollow ones are solid for contact, with
a dark disk drawn where the opening is.
"""

from __future__ import annotations

from arm_agent.objects.base import ObjectSpec, box, disk, grasp, polyline, rod, vessel

MUG = ObjectSpec(
    name="mug",
    description="a ceramic coffee mug with a loop handle",
    parts=(
        *vessel("body", "inside", radius=0.039, height=0.09, wall=0.005, mass=0.22),
        # The handle is a loop in the xz plane, far enough out that a finger fits between it and the body.
        *polyline("body", radius=0.007, mass=0.035,
                  points=((0.035, 0, 0.075), (0.066, 0, 0.075), (0.066, 0, 0.022), (0.035, 0, 0.022))),
    ),
    grasps=(grasp("handle", (0.066, 0.0, 0.045), 0.014, length_m=0.045),),
    palette={"body": (0.80, 0.15, 0.15, 1.0), "inside": (0.35, 0.06, 0.06, 1.0)},
)

FRYING_PAN = ObjectSpec(
    name="frying pan",
    description="a non-stick frying pan with a long black handle",
    parts=(
        *vessel("pan", "coating", radius=0.11, height=0.04, wall=0.01, mass=0.3),
        rod("handle", radius=0.011, start=(0.1, 0, 0.03), end=(0.29, 0, 0.045), mass=0.12),
    ),
    grasps=(grasp("handle", (0.19, 0.0, 0.0371), 0.022, axis=(0.19, 0.0, 0.015), length_m=0.19),),
    palette={"pan": (0.30, 0.30, 0.32, 1.0), "coating": (0.08, 0.08, 0.09, 1.0), "handle": (0.05, 0.05, 0.05, 1.0)},
)

KITCHEN_KNIFE = ObjectSpec(
    name="kitchen knife",
    description="a chef's knife with a steel blade and a black handle",
    parts=(
        box("blade", half=(0.1, 0.02, 0.001), pos=(0.1, 0, 0.001), mass=0.08),
        box("handle", half=(0.055, 0.013, 0.012), pos=(-0.055, 0, 0.012), mass=0.08),
    ),
    grasps=(grasp("handle", (-0.055, 0.0, 0.012), 0.026, length_m=0.11),),
    palette={"blade": (0.78, 0.79, 0.80, 1.0), "handle": (0.08, 0.08, 0.08, 1.0)},
)

KETTLE = ObjectSpec(
    name="kettle",
    description="a stove-top kettle with an arched handle over the lid",
    parts=(
        disk("body", radius=0.075, half_height=0.055, pos=(0, 0, 0.055), mass=0.38),
        disk("lid", radius=0.05, half_height=0.005, pos=(0, 0, 0.115), mass=0.03),
        rod("body", radius=0.011, start=(0.06, 0, 0.05), end=(0.12, 0, 0.1), mass=0.03),
        # A stove-top kettle's arched handle: the top bar is where a hand goes.
        *polyline("handle", radius=0.009, mass=0.05,
                  points=((-0.045, 0, 0.105), (-0.04, 0, 0.165), (0.04, 0, 0.165), (0.045, 0, 0.105))),
    ),
    grasps=(grasp("handle", (0.0, 0.0, 0.165), 0.018, length_m=0.09),),
    palette={"body": (0.75, 0.76, 0.78, 1.0), "lid": (0.65, 0.66, 0.68, 1.0), "handle": (0.06, 0.06, 0.06, 1.0)},
)

SPATULA = ObjectSpec(
    name="spatula",
    description="a nylon kitchen turner with a wooden handle",
    parts=(
        box("blade", half=(0.045, 0.04, 0.0015), pos=(0.05, 0, 0.0015), mass=0.03),
        box("blade", half=(0.02, 0.008, 0.004), pos=(-0.012, 0, 0.004), mass=0.005),
        box("handle", half=(0.08, 0.012, 0.012), pos=(-0.11, 0, 0.012), mass=0.06),
    ),
    grasps=(grasp("handle", (-0.12, 0.0, 0.012), 0.024, length_m=0.16),),
    palette={"blade": (0.10, 0.10, 0.10, 1.0), "handle": (0.62, 0.45, 0.28, 1.0)},
)

SAUCEPAN = ObjectSpec(
    name="saucepan",
    description="a stainless-steel saucepan with a long handle",
    parts=(
        *vessel("pot", "inside", radius=0.08, height=0.09, wall=0.006, mass=0.35),
        rod("handle", radius=0.011, start=(0.075, 0, 0.07), end=(0.25, 0, 0.078), mass=0.1),
    ),
    grasps=(grasp("handle", (0.17, 0.0, 0.0743), 0.022, axis=(0.175, 0.0, 0.008), length_m=0.175),),
    # Brushed steel inside and out: the inside a shade darker, where the light falls less.
    palette={"pot": (0.78, 0.79, 0.81, 1.0), "inside": (0.62, 0.63, 0.65, 1.0), "handle": (0.07, 0.07, 0.07, 1.0)},
)

BOTTLE = ObjectSpec(
    name="bottle",
    description="a half-litre plastic water bottle, standing, with a blue cap",
    parts=(
        disk("body", radius=0.033, half_height=0.075, pos=(0, 0, 0.075), mass=0.33),
        disk("label", radius=0.0335, half_height=0.025, pos=(0, 0, 0.08), mass=0.0),
        disk("body", radius=0.024, half_height=0.01, pos=(0, 0, 0.16), mass=0.005),
        disk("body", radius=0.014, half_height=0.015, pos=(0, 0, 0.185), mass=0.005),
        disk("cap", radius=0.015, half_height=0.01, pos=(0, 0, 0.208), mass=0.005),
    ),
    grasps=(grasp("cap", (0.0, 0.0, 0.2), 0.03, length_m=0.03, symmetric=True),),
    palette={"body": (0.72, 0.85, 0.92, 1.0), "label": (0.15, 0.45, 0.80, 1.0), "cap": (0.10, 0.25, 0.70, 1.0)},
)

OBJECTS = (MUG, FRYING_PAN, KITCHEN_KNIFE, KETTLE, SPATULA, SAUCEPAN, BOTTLE)
