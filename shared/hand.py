"""The Franka hand as a top-down pick uses it: how deep the grasp goes (the
cell's one rule, used by the arm that moves the hand there and by the
refined method that checks, on the depth map, what the fingers will close
on at that depth) and how wide its finger pads are.

The TCP (between the finger pads) goes ``grasp_depth_m`` below the grasp
point, which lies on the top of the part; never below the part's middle
height (a low part is taken at its middle, not scraped off the table) and
never lower than ``min_tcp_height_m`` above the table. The Franka hand's
fingertips reach :data:`FINGER_TIP_BELOW_TCP_M` below the TCP (pads 22 mm
long, centred on it). Heights in metres above the table.
"""

from __future__ import annotations

GRASP_DEPTH_M = 0.035
MIN_TCP_HEIGHT_M = 0.014
FINGER_TIP_BELOW_TCP_M = 0.011
FINGER_PAD_WIDTH_M = 0.018  # along the grasp axis: the pads close on a strip this wide, not on a line


def tcp_height(top_m: float, *, grasp_depth_m: float = GRASP_DEPTH_M,
               min_tcp_height_m: float = MIN_TCP_HEIGHT_M) -> float:
    """TCP height above the table for a grasp point on a surface ``top_m`` above it."""
    return max(top_m - grasp_depth_m, top_m / 2.0, min_tcp_height_m)


def fingertip_height(top_m: float) -> float:
    """How high above the table the fingertips stop for a grasp on a surface ``top_m`` above it."""
    return tcp_height(top_m) - FINGER_TIP_BELOW_TCP_M
