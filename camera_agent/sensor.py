"""What a real RGB-D camera makes of a perfect render: ``ideal`` (the render as it is) or ``realistic``.

The realistic model is an active stereo camera of the Intel RealSense D435
kind, applied to the rendered colour and metric depth:

- depth noise grows with the square of the distance: the stereo RMS error is
  ``σ_z = z² · subpixel / (f_px · baseline)`` (Intel's D400 tuning guide,
  "Depth RMS error"), with the D435's 50 mm baseline, a subpixel accuracy of
  0.08 (its datasheet's typical value) and the focal length of its 87° wide
  depth field of view at our image width (about 4.7 mm at 1 m for 640 px);
- holes: at depth edges (stereo occlusion and the matcher's invalidation band,
  ``edge_px`` wide beside any jump over ``edge_jump_m``), on dark surfaces
  (too little reflected infrared: luminance under ``dark_level``, dropped with
  ``dark_drop``) and on shiny ones (specular highlights over
  ``shiny_level``), and a sparse random dropout;
- depth reported in whole millimetres (the camera's ``z16`` stream), and
  misregistered against the colour by ``shift_px`` (a residual extrinsic
  calibration error of a pixel or two);
- colour: Gaussian blur (``blur_sigma_px``, lens and motion) and Gaussian
  read noise (``rgb_noise``, 8-bit levels).

Noise is drawn from ``seed`` and the frame's stamp, so a frame of a scene is
the same every run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from shared.errors import ConfigError

SENSORS = ("ideal", "realistic")


@dataclass(frozen=True, kw_only=True)
class SensorConfig:
    """The sensor model and its parameters (lengths in m, angles in degrees, images in pixels)."""

    kind: str = "ideal"
    seed: int = 0
    baseline_m: float = 0.050  # D435 stereo baseline
    subpixel: float = 0.08  # D435 typical subpixel accuracy
    depth_hfov_deg: float = 87.0  # D435 depth field of view, horizontal
    edge_jump_m: float = 0.02
    edge_px: int = 2
    dark_level: float = 30.0  # luminance (0-255) under which infrared returns too weakly
    dark_drop: float = 0.7
    shiny_level: float = 248.0
    dropout: float = 0.005
    shift_px: tuple[int, int] = (2, 1)  # depth against colour, (columns, rows)
    blur_sigma_px: float = 0.8
    rgb_noise: float = 3.0

    def __post_init__(self) -> None:
        if self.kind not in SENSORS:
            raise ConfigError(f"sensor {self.kind!r}: expected one of {', '.join(SENSORS)}")
        for name in ("baseline_m", "subpixel", "edge_jump_m"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name}: expected > 0, got {getattr(self, name)}")
        for name in ("dark_drop", "dropout"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name}: expected a probability in [0, 1], got {getattr(self, name)}")


def depth_sigma_m(z_m: np.ndarray, *, config: SensorConfig, width_px: int) -> np.ndarray:
    """The stereo depth RMS error (m) at distance ``z_m`` for an image ``width_px`` wide."""
    f_px = width_px / (2.0 * math.tan(math.radians(config.depth_hfov_deg) / 2.0))
    return z_m**2 * config.subpixel / (f_px * config.baseline_m)


def apply_sensor(rgb: np.ndarray, depth_m: np.ndarray, *, config: SensorConfig, stamp_ns: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The colour (H, W, 3 uint8) and depth (H, W float32 m, 0 = none) the sensor would report."""
    if config.kind == "ideal":
        return rgb, depth_m
    rng = np.random.default_rng([config.seed, stamp_ns & 0xFFFFFFFF, stamp_ns >> 32])
    return _colour(rgb, config=config, rng=rng), _depth(depth_m, rgb, config=config, rng=rng)


def _colour(rgb: np.ndarray, *, config: SensorConfig, rng: np.random.Generator) -> np.ndarray:
    out = cv2.GaussianBlur(rgb, (0, 0), config.blur_sigma_px) if config.blur_sigma_px > 0 else rgb
    noisy = out.astype(np.float32) + rng.normal(0.0, config.rgb_noise, out.shape).astype(np.float32)
    return np.clip(noisy, 0, 255).astype(np.uint8)


def _depth(depth_m: np.ndarray, rgb: np.ndarray, *, config: SensorConfig, rng: np.random.Generator) -> np.ndarray:
    valid = depth_m > 0
    z = depth_m + rng.normal(size=depth_m.shape).astype(np.float32) * depth_sigma_m(
        depth_m, config=config, width_px=depth_m.shape[1]).astype(np.float32)
    luminance = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    holes = _edges(depth_m, config=config)
    holes |= (luminance < config.dark_level) & (rng.random(depth_m.shape) < config.dark_drop)
    holes |= luminance > config.shiny_level
    holes |= rng.random(depth_m.shape) < config.dropout
    z = np.where(valid & ~holes, np.round(z * 1000.0) / 1000.0, 0.0).astype(np.float32)
    dx, dy = config.shift_px
    return np.roll(z, shift=(dy, dx), axis=(0, 1))


def _edges(depth_m: np.ndarray, *, config: SensorConfig) -> np.ndarray:
    """Pixels within ``edge_px`` of a jump in depth larger than ``edge_jump_m``."""
    jump = np.zeros(depth_m.shape, dtype=bool)
    jump[:, 1:] |= np.abs(np.diff(depth_m, axis=1)) > config.edge_jump_m
    jump[1:, :] |= np.abs(np.diff(depth_m, axis=0)) > config.edge_jump_m
    if config.edge_px <= 0:
        return jump
    kernel = np.ones((2 * config.edge_px + 1, 2 * config.edge_px + 1), np.uint8)
    return cv2.dilate(jump.astype(np.uint8), kernel).astype(bool)
