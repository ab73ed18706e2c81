"""A virtual X display's screen read back: Xvfb's ``-fbdir`` frame buffer (XWD) as RGB pixels.

Xvfb keeps its screen memory-mapped in ``DIR/Xvfb_screen0``, an XWD file (header, colour map,
pixels), so the screen can be read at any moment without a screenshot tool.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SCREEN_FILE = "Xvfb_screen0"
# PyBullet's GUI: the 3-D view's background and ground grid (RGB).
BACKGROUND = (178, 178, 204)
GRID = (153, 153, 153)


def read_xwd(path: Path) -> np.ndarray:
    """The pixels of a 24-bit TrueColor XWD file as ``(height, width, 3)`` uint8 RGB."""
    raw = Path(path).read_bytes()
    header = np.frombuffer(raw[:100], ">u4")
    header_size, depth, width, height = (int(v) for v in header[[0, 3, 4, 5]])
    byte_order, bits_per_pixel, bytes_per_line, n_colours = (int(v) for v in
                                                             header[[7, 11, 12, 19]])
    if depth != 24 or bits_per_pixel != 32:
        raise ValueError(f"{path}: depth {depth}, {bits_per_pixel} bits per pixel; expected a "
                         "24-bit screen (Xvfb -screen 0 WxHx24)")
    start = header_size + 12 * n_colours
    pixels = np.frombuffer(raw[start:start + bytes_per_line * height], np.uint8)
    pixels = pixels.reshape(height, bytes_per_line)[:, :4 * width].reshape(height, width, 4)
    # 32-bit pixels 0x00RRGGBB: bytes B, G, R, 0 when least significant byte first.
    return pixels[..., [2, 1, 0]] if byte_order == 0 else pixels[..., [1, 2, 3]]


def robot_pixels(rgb: np.ndarray) -> int:
    """Pixels of the 3-D view drawn in the Panda's colours: neutral greys and whites that are
    neither the background nor the ground grid (the left and right GUI panels cut away)."""
    height, width, _ = rgb.shape
    view = rgb[30:, int(0.33 * width):int(0.96 * width)].astype(int)
    neutral = np.ptp(view, axis=2) < 12
    grid = np.all(view == GRID, axis=2)
    return int(np.count_nonzero(neutral & ~grid & (view.min(axis=2) > 60)))
