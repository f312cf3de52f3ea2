"""The object against a textured background (wood grain, cloth, a cluttered desk), from colour alone.

A background with texture defeats a per-pixel colour model: grain and weave
spread the border's colours over everything. Here the image border is
background for certain, the rest is left open, and colour mixture models of
both with a graph cut (GrabCut, Rother et al. 2004, as OpenCV implements
it) settle which pixels belong to the object, so the boundary follows colour
edges and the table's texture is explained by its own mixture.

:func:`textured_border` tells whether the border has texture (its median
gradient, grey levels per pixel at the analysis resolution, pixel noise
blurred away); the plain table of the simulated cell has none. GrabCut runs on at most
``CUT_SIDE_PX`` pixels a side: about half a second here.
"""

from __future__ import annotations

import cv2
import numpy as np

CUT_SIDE_PX = 160
CUT_ITERATIONS = 4
# Median border gradient (grey levels per pixel, after a blur of TEXTURE_BLUR_PX that takes out pixel
# noise) over which a background counts as textured. Measured at 320 px: wood and cloth tables 16–27,
# the cup photo 20; the plain table 0 (1.5 with the realistic sensor's noise), noisy synthetic tables ≤ 8.
TEXTURE_LEVEL = 10.0
TEXTURE_BLUR_PX = 1.0
OPEN_RING_FRAC = 0.15  # the band inside the border left to GrabCut as probably background
# An object on a textured surface cuts out in one piece (its largest part holds all of the cut on the
# textured renders and the cup photo); a textured scene (fur, a face, a crowd) cuts into fragments
# (55 % for a cat, 81 % for a person): then the cut says nothing and the colour model judges.
MIN_LARGEST_SHARE = 0.9


def border_strip(shape: tuple[int, int], frac: float) -> np.ndarray:
    """(h, w) bool: the image border, ``frac`` of the short side wide (2 px at least)."""
    b = max(2, round(frac * min(shape)))
    mask = np.zeros(shape, bool)
    mask[:b], mask[-b:], mask[:, :b], mask[:, -b:] = True, True, True, True
    return mask


def textured_border(rgb: np.ndarray, *, border_frac: float) -> bool:
    """Whether the border of ``rgb`` (uint8) is textured rather than a smooth (shaded) surface."""
    grey = cv2.GaussianBlur(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32), (0, 0), TEXTURE_BLUR_PX)
    gradient = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1))
    return float(np.median(gradient[border_strip(grey.shape, border_frac)])) > TEXTURE_LEVEL


def separate_from_background(rgb: np.ndarray, *, border_frac: float) -> np.ndarray | None:
    """(h, w) bool: the pixels of ``rgb`` (uint8) that GrabCut does not explain as the border's background;
    None when the cut falls apart into pieces (a textured scene, not an object on a surface)."""
    h, w = rgb.shape[:2]
    scale = min(1.0, CUT_SIDE_PX / max(h, w))
    small = cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale < 1 else rgb
    sh, sw = small.shape[:2]
    labels = np.full((sh, sw), cv2.GC_PR_FGD, np.uint8)
    labels[border_strip((sh, sw), OPEN_RING_FRAC)] = cv2.GC_PR_BGD
    labels[border_strip((sh, sw), border_frac)] = cv2.GC_BGD
    background, foreground = np.zeros((1, 65)), np.zeros((1, 65))
    # GrabCut seeds its colour mixtures by k-means from OpenCV's per-thread random generator, which every
    # earlier call has moved on: without a fixed seed one image cuts differently from call to call.
    cv2.setRNGSeed(0)
    try:
        cv2.grabCut(np.ascontiguousarray(small), labels, None, background, foreground, CUT_ITERATIONS,
                    cv2.GC_INIT_WITH_MASK)
    except cv2.error:  # one colour everywhere: nothing to cut
        return np.zeros((h, w), bool)
    found = ((labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)).astype(np.float32)
    mask = cv2.resize(found, (w, h), interpolation=cv2.INTER_LINEAR) > 0.5
    return mask if largest_share(mask) >= MIN_LARGEST_SHARE else None


def largest_share(mask: np.ndarray) -> float:
    """The share of ``mask`` its largest 8-connected piece holds (0 for an empty mask)."""
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    return float(stats[1:, cv2.CC_STAT_AREA].max() / mask.sum()) if n > 1 else 0.0
