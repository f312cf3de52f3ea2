"""Tools: hammer, screwdriver, wrench, brush, stapler.

Long tools lie flat; their grips are as tall as their heads, so the thin
shafts between them stay clear of the table for the fingers.
"""

from __future__ import annotations

from arm_agent.objects.base import ObjectSpec, box, grasp, rod

HAMMER = ObjectSpec(
    name="hammer",
    description="a claw hammer with a steel head and a rubber grip",
    parts=(
        box("head", half=(0.014, 0.05, 0.017), pos=(0.1, 0, 0.017), mass=0.32),
        rod("shaft", radius=0.012, start=(-0.05, 0, 0.017), end=(0.09, 0, 0.017), mass=0.06),
        box("grip", half=(0.045, 0.015, 0.017), pos=(-0.09, 0, 0.017), mass=0.08),
    ),
    grasps=(grasp("grip", (-0.09, 0.0, 0.017), 0.03, length_m=0.09), grasp("neck", (0.035, 0.0, 0.017), 0.024, length_m=0.08)),
    palette={"head": (0.42, 0.43, 0.45, 1.0), "shaft": (0.90, 0.72, 0.10, 1.0), "grip": (0.08, 0.08, 0.08, 1.0)},
)

SCREWDRIVER = ObjectSpec(
    name="screwdriver",
    description="a flat-head screwdriver with a red and black handle",
    parts=(
        box("handle", half=(0.05, 0.015, 0.015), pos=(-0.05, 0, 0.015), mass=0.06),
        box("cap", half=(0.004, 0.0152, 0.0152), pos=(-0.097, 0, 0.015), mass=0.0),
        rod("shaft", radius=0.003, start=(0.0, 0, 0.015), end=(0.1, 0, 0.015), mass=0.02),
    ),
    grasps=(grasp("handle", (-0.05, 0.0, 0.015), 0.03, length_m=0.1),),
    palette={"handle": (0.80, 0.10, 0.10, 1.0), "cap": (0.08, 0.08, 0.08, 1.0), "shaft": (0.80, 0.80, 0.82, 1.0)},
)

WRENCH = ObjectSpec(
    name="wrench",
    description="an adjustable wrench with a red rubber grip",
    parts=(
        box("steel", half=(0.025, 0.03, 0.013), pos=(0.1, 0, 0.013), mass=0.15),
        box("jaw", half=(0.012, 0.01, 0.0131), pos=(0.118, 0.022, 0.013), mass=0.0),
        box("steel", half=(0.06, 0.011, 0.006), pos=(0.015, 0, 0.013), mass=0.08),
        box("grip", half=(0.045, 0.014, 0.013), pos=(-0.09, 0, 0.013), mass=0.06),
    ),
    grasps=(grasp("grip", (-0.09, 0.0, 0.013), 0.028, length_m=0.09), grasp("shaft", (0.02, 0.0, 0.013), 0.022, length_m=0.12)),
    palette={"steel": (0.70, 0.71, 0.73, 1.0), "jaw": (0.50, 0.51, 0.53, 1.0), "grip": (0.75, 0.12, 0.10, 1.0)},
)

BRUSH = ObjectSpec(
    name="brush",
    description="a dish brush with a long handle and a bristle head",
    parts=(
        box("head", half=(0.03, 0.022, 0.018), pos=(0.1, 0, 0.018), mass=0.04),
        box("bristles", half=(0.026, 0.026, 0.012), pos=(0.1, 0, 0.018), mass=0.0),
        # The tuft sticks out past the head's end: what tells a brush from a paddle seen from above.
        box("bristles", half=(0.01, 0.02, 0.014), pos=(0.14, 0, 0.018), mass=0.0),
        box("handle", half=(0.08, 0.011, 0.013), pos=(-0.01, 0, 0.013), mass=0.05),
    ),
    grasps=(grasp("handle", (-0.04, 0.0, 0.013), 0.022, length_m=0.16),),
    palette={"head": (0.20, 0.55, 0.30, 1.0), "bristles": (0.95, 0.93, 0.85, 1.0), "handle": (0.20, 0.55, 0.30, 1.0)},
)

STAPLER = ObjectSpec(
    name="stapler",
    description="a desk stapler with a black base and a red arm",
    parts=(
        box("base", half=(0.075, 0.019, 0.006), pos=(0, 0, 0.006), mass=0.12),
        box("magazine", half=(0.06, 0.012, 0.0025), pos=(0.005, 0, 0.0135), mass=0.02),
        box("arm", half=(0.07, 0.018, 0.01), pos=(0.005, 0, 0.025), mass=0.15),
        box("base", half=(0.012, 0.019, 0.015), pos=(-0.063, 0, 0.015), mass=0.02),
    ),
    grasps=(grasp("body", (0.01, 0.0, 0.02), 0.038, length_m=0.15),),
    palette={"base": (0.10, 0.10, 0.11, 1.0), "magazine": (0.60, 0.61, 0.63, 1.0), "arm": (0.75, 0.10, 0.12, 1.0)},
)

OBJECTS = (HAMMER, SCREWDRIVER, WRENCH, BRUSH, STAPLER)
