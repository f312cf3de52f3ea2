"""How the camera encodes its frames: the choice of encodings and their options.

Measured by ``bench/bench_camera.py`` at 640x480 on the 2-core development
machine (arm cell scene, overhead camera; "noisy" adds a real sensor's noise,
sigma 2 grey levels and 1 mm, which is what real frames look like to a codec).
Bandwidth and CPU are at 30 Hz; CPU is the share of one core spent encoding
(camera) and decoding (each subscriber); "clean / noisy":

======================  ==================  ============  ============  ============
encoding                bytes per image     MB/s @30 Hz   encode CPU    decode CPU
======================  ==================  ============  ============  ============
rgb8                    921 600             27.6          < 0.5 %       < 0.3 %
png, zlib level 1       42 517 / 486 478    1.3 / 14.6    18 / 54 %     7 / 20 %
jpeg q90                9 502 / 24 530      0.3 / 0.7     2 / 2.3 %     2.5 / 3.2 %
depth_f32_m             1 228 800           36.9          2 %           0.2 %
depth_u16_mm            614 400             18.4          2.4 %         0.3 %
png_depth_u16_mm, l. 1  5 139 / 166 591     0.2 / 5.0     12 / 29 %     2.3 / 9 %
======================  ==================  ============  ============  ============

At 30 Hz raw colour + float depth is 2.15 MB per frame, 65 MB/s: almost free
in CPU, fine on loopback and wired Gigabit, and exact. JPEG colour + 16-bit
PNG depth is 15–190 kB per frame (0.4–6 MB/s) for 14–31 % of a core: the
choice for Wi-Fi, remote machines or long recordings. PNG colour costs more
CPU than it saves once there is sensor noise. The default is raw: the cell's
agents usually share a machine or a switch, and raw depth is lossless.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.images import (DEFAULT_JPEG_QUALITY, DEFAULT_PNG_LEVEL, DEPTH_ENCODINGS, RGB_ENCODINGS,
                           encode_depth, encode_rgb)
from shared.messages import Image
from shared.errors import ConfigError

# What the CLI offers for depth: the lossless float and the compact 16-bit PNG
# (raw u16 is accepted too: half the bytes of float32 at no CPU).
DEPTH_CHOICES = ("depth_f32_m", "png_depth_u16_mm", "depth_u16_mm")


@dataclass(frozen=True, kw_only=True)
class EncodingConfig:
    """Encodings of a frame's colour and depth images."""

    rgb: str = "rgb8"
    depth: str = "depth_f32_m"
    jpeg_quality: int = DEFAULT_JPEG_QUALITY
    png_level: int = DEFAULT_PNG_LEVEL

    def __post_init__(self) -> None:
        if self.rgb not in RGB_ENCODINGS:
            raise ConfigError(f"rgb encoding {self.rgb!r}: expected one of {list(RGB_ENCODINGS)}")
        if self.depth not in DEPTH_ENCODINGS:
            raise ConfigError(f"depth encoding {self.depth!r}: expected one of {list(DEPTH_ENCODINGS)}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ConfigError(f"jpeg quality {self.jpeg_quality}: expected 1..100")
        if not 0 <= self.png_level <= 9:
            raise ConfigError(f"png level {self.png_level}: expected 0..9 (zlib)")


def encode_view(rgb: np.ndarray, depth_m: np.ndarray | None, config: EncodingConfig) -> tuple[Image, Image | None]:
    """Colour (H, W, 3) uint8 and depth (H, W) metres as the configured images."""
    rgb_image = encode_rgb(rgb, config.rgb, jpeg_quality=config.jpeg_quality, png_level=config.png_level)
    if depth_m is None:
        return rgb_image, None
    return rgb_image, encode_depth(depth_m, config.depth, png_level=config.png_level)
