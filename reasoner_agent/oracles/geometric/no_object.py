"""Whether the geometric oracle sees an object to grasp at all.

Its segmentation always proposes *something* that differs from the image's
border: on an empty table nothing does, but a photo of a cat or of a person
fills the frame, its border is fur or a face, and the proposal is a patch of
the same fur. An object on a surface stands out from what surrounds it by
far more than that surrounding varies in itself; a patch of a textured scene
does not. So, with the object mask at work resolution:

- nothing found: no object;
- found by depth (it stands above a fitted table plane): an object;
- found by the cut against a textured border (one clean piece, see
  :mod:`~reasoner_agent.oracles.geometric.background`; a textured scene
  cuts into fragments and is left to the colour model): an object, since a
  grainy surround's spread hides any contrast (0.3 for a cup on wood);
- found by colour: an object when its mean colour lies at least
  ``MIN_CONTRAST`` times the surrounding ring's own colour spread from the
  ring's mean colour. On the cell's library the least contrast is 1.8 (a
  pale bottle, RGB only); on photos of a cat or a man it is 0.7;
- and, found by colour, when it holds at least ``MIN_SHARE`` of all that
  stands out from the background: an object on a surface is most of it
  (the library's renders at least 0.88, photos of things on a table or a
  desk 0.52 and over, five things on a desk among them), while in a
  photo of a building the most central of many details (windows,
  ornaments, birds against the sky) holds 4 %.

Kept apart from the segmentation so that a better segmentation (textured
tables in real photographs) and this check can change independently.
"""

from __future__ import annotations

import cv2
import numpy as np

from reasoner_agent.oracles.geometric.shape import ObjectShape

MIN_CONTRAST = 1.2  # object-to-ring colour distance over the ring's colour spread
RING_REL = 0.5  # ring width, of the square root of the object's area
MIN_SHARE = 0.2  # of all the colour model finds standing out, for its principal piece to be an object


def contrast(rgb_work: np.ndarray, mask: np.ndarray) -> float:
    """Distance (Lab) between the mean colours of ``mask`` and a ring around it,
    over the ring's own spread (RMS distance from its mean). ``rgb_work`` is the
    image at the mask's resolution, uint8 RGB."""
    m = mask.astype(np.uint8)
    r = max(3, int(RING_REL * np.sqrt(m.sum())))
    ring = (cv2.dilate(m, np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0) & (m == 0)
    if not ring.any():  # the object fills the picture: nothing around it to stand out from
        return 0.0
    lab = cv2.cvtColor(rgb_work.astype(np.float32) / 255.0, cv2.COLOR_RGB2LAB)
    inside, around = lab[m > 0], lab[ring]
    spread = float(np.sqrt(((around - around.mean(axis=0)) ** 2).sum(axis=1).mean()))
    return float(np.linalg.norm(inside.mean(axis=0) - around.mean(axis=0))) / max(spread, 1e-3)


def no_object_reason(rgb_work: np.ndarray, shape: ObjectShape) -> str:
    """Why there is no object to grasp in an analysed image ("" when there is one).
    ``rgb_work`` is the RGB image at the shape's work resolution."""
    if not shape.found or shape.mask is None:
        return "nothing stands out from the background (an empty surface?)"
    if shape.source in ("depth", "texture"):
        return ""
    c = contrast(rgb_work, shape.mask)
    if c < MIN_CONTRAST:
        return (f"what stands out ({shape.image_frac:.0%} of the picture) differs from its surroundings no more than "
                f"they vary in themselves (contrast {c:.1f}, an object has at least {MIN_CONTRAST}): a textured "
                "scene such as fur, a face or a crowd, not an object on a surface")
    if shape.share < MIN_SHARE:
        return (f"what stands out is scattered over the picture (the most central piece holds {shape.share:.0%} of it, "
                f"an object at least {MIN_SHARE:.0%}): a scene of many details such as a building, "
                "not an object on a surface")
    return ""
