"""The textured room: a wood or cloth table top and lighting drawn from the scene's seed.

``plain`` (the default) is the cell's flat blue-grey laminate and fixed
lights; ``textured`` gives the table a procedural texture (wood: grain
along x with rings and knots; cloth: a woven two-tone twill) and draws the
key light's direction, intensity and colour temperature from the seed, so a
run over seeds sees tables and lighting the way real photographs do.
Textures are made here (no files) and travel with the model as PNG assets.
"""

from __future__ import annotations

import cv2
import mujoco
import numpy as np

SCENES = ("plain", "textured")
TEXTURE_PX = 512


def wood_texture(rng: np.random.Generator, *, size: int = TEXTURE_PX) -> np.ndarray:
    """An RGB (size, size, 3) uint8 wood grain: warm browns, rings warped by low-frequency noise."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    warp = cv2.resize(rng.normal(0, 1, (8, 8)).astype(np.float32), (size, size), interpolation=cv2.INTER_CUBIC)
    rings = np.sin(2 * np.pi * (rng.uniform(12, 24) * y + 0.6 * warp + 0.05 * np.sin(6 * x)))
    fine = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), 1.0)
    tone = 0.5 + 0.25 * rings + 0.08 * fine
    light, dark = np.array(rng.uniform([0.62, 0.42, 0.24], [0.78, 0.55, 0.33])), np.array([0.36, 0.22, 0.12])
    rgb = dark + (light - dark) * np.clip(tone, 0, 1)[..., None]
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def cloth_texture(rng: np.random.Generator, *, size: int = TEXTURE_PX) -> np.ndarray:
    """An RGB woven twill: two tones of a colour drawn from the seed, a diagonal weave, fibre noise."""
    y, x = np.mgrid[0:size, 0:size]
    weave = ((x + y) // 4 % 2).astype(np.float32)
    base = np.array(rng.uniform([0.15, 0.15, 0.15], [0.75, 0.65, 0.6]))
    fibre = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), 0.7)
    rgb = base * (0.82 + 0.18 * weave + 0.06 * fibre)[..., None]
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def add_textured_table(spec: mujoco.MjSpec, table_geom: mujoco.MjsGeom, *, seed: int) -> None:
    """Give ``table_geom`` a wood or cloth texture drawn from ``seed`` (a PNG asset in ``spec``)."""
    rng = np.random.default_rng([seed, 7])
    kind = "wood" if rng.random() < 0.5 else "cloth"
    image = wood_texture(rng) if kind == "wood" else cloth_texture(rng)
    ok, png = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("cannot encode the table texture")
    name = f"table_{kind}.png"
    spec.assets = {**spec.assets, name: png.tobytes()}
    spec.add_texture(name="table_texture", type=mujoco.mjtTexture.mjTEXTURE_2D, file=name)
    material = spec.add_material(name="table_material", texrepeat=[2.0, 2.0], texuniform=True,
                                 specular=0.3 if kind == "wood" else 0.05, shininess=0.4 if kind == "wood" else 0.1)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "table_texture"
    table_geom.material = "table_material"
    table_geom.rgba = [1.0, 1.0, 1.0, 1.0]


def seeded_lights(seed: int) -> list[tuple[list[float], float, list[float]]]:
    """(position, diffuse intensity, colour) of the key and fill lights for ``seed``."""
    rng = np.random.default_rng([seed, 11])
    azimuth, elevation = rng.uniform(-np.pi, np.pi), rng.uniform(np.radians(40), np.radians(80))
    key = [0.5 + 2.0 * np.cos(azimuth) * np.cos(elevation), 2.0 * np.sin(azimuth) * np.cos(elevation),
           2.0 * np.sin(elevation)]
    warmth = rng.uniform(-0.12, 0.12)  # warm (tungsten) to cool (daylight)
    colour = [1.0 + warmth, 1.0, 1.0 - warmth]
    return [(key, float(rng.uniform(0.4, 0.8)), colour), ([-0.5, 1.0, 2.5], float(rng.uniform(0.1, 0.3)), [1, 1, 1])]
