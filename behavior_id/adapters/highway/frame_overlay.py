"""Marks drawn on a rendered highway-env frame: risk rings and a legend (Pillow)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from PIL import Image, ImageDraw

#: Vehicle colours [RGB] by most likely maneuver, and of the vehicles not tracked.
MANEUVER_COLORS = {"straight": (100, 200, 255), "left": (200, 0, 200), "right": (255, 140, 0),
                   "untracked": (160, 160, 160)}
#: Ring colours [RGB] by risk horizon.
RING_COLORS = {"near_term": (230, 0, 0), "long_horizon": (255, 215, 0)}
#: Legend entries: label and colour, in drawing order.
LEGEND = (*((name if name in ("straight", "untracked") else f"lane change {name}", color)
            for name, color in MANEUVER_COLORS.items()),
          *((f"{name.replace('_', '-')} risk", color) for name, color in RING_COLORS.items()))


def annotate(frame: np.ndarray, rings: Sequence[tuple[tuple[int, int], str]], radius: int
             ) -> np.ndarray:
    """Draw a ring [px] around each ``(pixel, horizon label)`` and the legend.

    Args:
        frame: RGB frame ``(H, W, 3)`` uint8.
        rings: Pixel centre and risk horizon (``near_term`` or ``long_horizon``) per vehicle.
        radius: Ring radius [px].

    Returns:
        A new RGB frame of the same shape.
    """
    image = Image.fromarray(np.ascontiguousarray(frame))
    draw = ImageDraw.Draw(image)
    r = max(int(radius), 3)
    for (px, py), label in rings:
        draw.ellipse((px - r, py - r, px + r, py + r), outline=RING_COLORS[label], width=2)
    x, y = 4, 4
    for label, color in LEGEND:
        if "risk" in label:
            draw.ellipse((x, y + 1, x + 8, y + 9), outline=color, width=2)
        else:
            draw.rectangle((x, y + 1, x + 8, y + 9), fill=color)
        draw.text((x + 12, y), label, fill=(255, 255, 255))
        x += 14 + int(draw.textlength(label)) + 10
    return np.asarray(image)
