"""Pictures of the treadmill: NumPy-only RGB frames, and a window where a display exists.

:func:`render_frame` draws, into a ``(400, 600, 3)`` ``uint8`` array and with NumPy only:

* left, the belt from above (forward is up): the belt (grey, its edges white, stripes moving
  with the belt speed), the bicycle's frame from the rear contact ``P`` to the front contact
  ``Q`` (black), its wheels (blue; red once a contact is off the belt) along the heading ``psi``
  and, for the front wheel, ``psi + delta cos(lam)``, and the seat-post force ``w`` as a red
  arrow (length 0.4 m per 280 N);
* right, the bicycle from behind: the belt section with the rear contact at ``y_P``, the
  bicycle and rider leaning by ``phi`` (faint lines at +-``max_roll``), and two bars at the
  bottom, steer angle ``delta`` (orange, full width at +-0.3 rad) and steer torque
  ``T_delta`` (purple, full width at +-``max_torque``).

:class:`HumanViewer` shows frames in a Matplotlib window; without a display (or without
Matplotlib) it warns once and shows nothing, so ``render_mode="human"`` never fails.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["FRAME_SHAPE", "COLOURS", "render_frame", "display_available", "HumanViewer"]

#: Shape of a frame: (height, width, RGB).
FRAME_SHAPE = (400, 600, 3)
_TOP_WIDTH = 360  # px, the top view; the rear view takes the rest
_WHEEL_RADIUS = 0.34  # [m], for the drawing only
_SEAT_POST_X = 0.23  # [m] ahead of the rear contact, for the drawing only

_OFF_BELT = (56, 84, 56)
_BELT = (170, 170, 170)
_STRIPE = (150, 150, 150)
_EDGE = (245, 245, 245)
_FRAME = (20, 20, 20)
_WHEEL = (30, 60, 160)
_WHEEL_OFF = (200, 30, 30)
_FORCE = (220, 30, 30)
_REAR_BG = (235, 235, 228)
_RIDER = (60, 60, 60)
_STEER = (240, 140, 20)
_TORQUE = (130, 50, 170)
_LIMIT = (200, 200, 200)

#: The colours (RGB, 0-255) of what :func:`render_frame` draws, by name: for a legend beside its
#: frames. ``"wheel_off"`` is a wheel whose contact is off the belt, ``"rear_background"`` the
#: rear view's background, ``"limit"`` the roll limits and the bars' scale marks.
COLOURS: Mapping[str, tuple[int, int, int]] = MappingProxyType(
    {
        "off_belt": _OFF_BELT,
        "belt": _BELT,
        "stripe": _STRIPE,
        "edge": _EDGE,
        "frame": _FRAME,
        "wheel": _WHEEL,
        "wheel_off": _WHEEL_OFF,
        "force": _FORCE,
        "rear_background": _REAR_BG,
        "rider": _RIDER,
        "steer": _STEER,
        "torque": _TORQUE,
        "limit": _LIMIT,
    }
)


def _segment(
    img: NDArray, p0: tuple[float, float], p1: tuple[float, float], width: float, color: tuple
) -> None:
    """Draw a thick segment between pixel points (col, row)."""
    (c0, r0), (c1, r1) = p0, p1
    pad = width / 2 + 1
    cmin, cmax = (
        int(max(0, math.floor(min(c0, c1) - pad))),
        int(min(img.shape[1], math.ceil(max(c0, c1) + pad))),
    )
    rmin, rmax = (
        int(max(0, math.floor(min(r0, r1) - pad))),
        int(min(img.shape[0], math.ceil(max(r0, r1) + pad))),
    )
    if cmin >= cmax or rmin >= rmax:
        return
    rows, cols = np.mgrid[rmin:rmax, cmin:cmax] + 0.5
    dc, dr = c1 - c0, r1 - r0
    length2 = dc * dc + dr * dr
    s = (
        np.zeros_like(cols)
        if length2 == 0
        else np.clip(((cols - c0) * dc + (rows - r0) * dr) / length2, 0, 1)
    )
    d2 = (cols - c0 - s * dc) ** 2 + (rows - r0 - s * dr) ** 2
    img[rmin:rmax, cmin:cmax][d2 <= (width / 2) ** 2] = color


def _disc(img: NDArray, centre: tuple[float, float], radius: float, color: tuple) -> None:
    _segment(img, centre, centre, 2 * radius, color)


def _rect(img: NDArray, c0: float, r0: float, c1: float, r1: float, color: tuple) -> None:
    c0, c1 = sorted((int(round(c0)), int(round(c1))))
    r0, r1 = sorted((int(round(r0)), int(round(r1))))
    img[max(r0, 0) : max(r1, 0), max(c0, 0) : max(c1, 0)] = color


def render_frame(
    *,
    phi: float,
    delta: float,
    psi: float,
    y_P: float,
    y_Q: float,
    v: float,
    t: float,
    w: float,
    T_delta: float,
    belt_width: float,
    wheelbase: float,
    lam: float,
    max_roll: float,
    max_torque: float,
) -> NDArray[np.uint8]:
    """One frame of the treadmill (see the module docstring).

    Parameters
    ----------
    phi, delta, psi : float
        roll, steer, heading [rad]
    y_P, y_Q : float
        rear and front contact lateral positions from the belt centre [m]
    v : float
        belt speed [m/s]; ``t`` : time [s] (moves the stripes)
    w : float
        seat-post force [N]; ``T_delta`` : steer torque [N m]
    belt_width, wheelbase : float
        [m]; ``lam`` steer axis tilt [rad]; ``max_roll`` [rad]; ``max_torque`` [N m]

    Returns
    -------
    ndarray, shape (400, 600, 3), uint8
    """
    height, width, _ = FRAME_SHAPE
    img = np.empty(FRAME_SHAPE, dtype=np.uint8)
    img[:, :_TOP_WIDTH] = _OFF_BELT
    img[:, _TOP_WIDTH:] = _REAR_BG
    half = belt_width / 2
    # ---- top view: forward is up, right is right; x = 0 at the rear contact -------------------
    span_y = half + 0.6
    s = min(_TOP_WIDTH / (2 * span_y), height / (wheelbase + 1.6))
    row0 = height - 0.7 * s

    def top(x: float, y: float) -> tuple[float, float]:
        return _TOP_WIDTH / 2 + y * s, row0 - x * s

    top_view = img[:, :_TOP_WIDTH]
    _rect(top_view, top(0, -half)[0], 0, top(0, half)[0], height, _BELT)
    spacing = 0.5
    offset = (v * t) % spacing
    x = -offset - spacing * math.ceil(row0 / s / spacing)
    while x < (row0 / s) + spacing:
        (cl, rr), (cr, _) = top(x, -half), top(x, half)
        _segment(top_view, (cl, rr), (cr, rr), 2, _STRIPE)
        x += spacing
    for edge in (-half, half):
        _segment(top_view, (top(0, edge)[0], 0), (top(0, edge)[0], height), 2, _EDGE)
    P, Q = top(0.0, y_P), top(wheelbase * math.cos(psi), y_Q)
    off = abs(y_P) > half or abs(y_Q) > half
    wheel = _WHEEL_OFF if off else _WHEEL
    for centre_xy, angle in (
        ((0.0, y_P), psi),
        ((wheelbase * math.cos(psi), y_Q), psi + delta * math.cos(lam)),
    ):
        cx, cy = centre_xy
        dx, dy = _WHEEL_RADIUS * math.cos(angle), _WHEEL_RADIUS * math.sin(angle)
        _segment(top_view, top(cx - dx, cy - dy), top(cx + dx, cy + dy), 6, wheel)
    _segment(top_view, P, Q, 3, _FRAME)
    if w != 0.0:
        sx, sy = _SEAT_POST_X, y_P + _SEAT_POST_X * psi
        length = 0.4 * w / 280.0
        tail, tip = top(sx, sy - length), top(sx, sy)
        _segment(top_view, tail, tip, 3, _FORCE)
        head = 0.06 * (1 if w > 0 else -1)
        _segment(top_view, top(sx + 0.04, sy - head), tip, 3, _FORCE)
        _segment(top_view, top(sx - 0.04, sy - head), tip, 3, _FORCE)
    # ---- rear view: from behind; right is right ----------------------------------------------
    rear = img[:, _TOP_WIDTH:]
    rw = width - _TOP_WIDTH
    s2 = min(rw / (2 * span_y), 180.0)
    ground = height - 90

    def back(y: float, z: float) -> tuple[float, float]:
        return rw / 2 + y * s2, ground - z * s2

    _rect(rear, back(-half, 0)[0], ground, back(half, 0)[0], ground + 8, _BELT)
    _segment(rear, back(-span_y, 0), back(span_y, 0), 2, _FRAME)
    base_y = y_P
    for sign in (-1, 1):
        _segment(
            rear, back(base_y, 0), back(base_y + sign * math.sin(max_roll), math.cos(max_roll)), 1, _LIMIT
        )
    lean = (math.sin(phi), math.cos(phi))
    _segment(rear, back(base_y, 0), back(base_y + 0.66 * lean[0], 0.66 * lean[1]), 7, wheel)
    _segment(rear, back(base_y, 0), back(base_y + 1.25 * lean[0], 1.25 * lean[1]), 4, _RIDER)
    bar = back(base_y + 0.95 * lean[0], 0.95 * lean[1])
    dy, dz = 0.25 * math.cos(phi), -0.25 * math.sin(phi)
    _segment(rear, (bar[0] - dy * s2, bar[1] + dz * s2), (bar[0] + dy * s2, bar[1] - dz * s2), 3, _RIDER)
    _disc(rear, back(base_y + 1.38 * lean[0], 1.38 * lean[1]), 0.1 * s2, _RIDER)
    centre = rw / 2
    for row, value, color in (
        (height - 50, delta / 0.3, _STEER),
        (height - 25, T_delta / max_torque, _TORQUE),
    ):
        value = max(-1.0, min(1.0, value))
        _segment(rear, (10, row), (rw - 10, row), 1, _LIMIT)
        _rect(rear, centre, row - 7, centre + value * (rw / 2 - 10), row + 7, color)
        _segment(rear, (centre, row - 10), (centre, row + 10), 1, _FRAME)
    return img


def display_available() -> bool:
    """Whether a window can be shown (Windows, macOS, or an X11/Wayland display)."""
    if sys.platform.startswith(("win", "darwin")):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class HumanViewer:
    """Show frames in a Matplotlib window; a no-op (with one warning) where that is impossible."""

    def __init__(self, title: str = "bikegym treadmill") -> None:
        self.title = title
        self._fig: Any = None  # matplotlib Figure and AxesImage once drawn
        self._image: Any = None
        self._disabled = False

    def show(self, frame: NDArray[np.uint8]) -> None:
        """Draw ``frame`` in the window (created on first use)."""
        if self._disabled:
            return
        if self._fig is None:
            if not display_available():
                self._disable("no display found (DISPLAY / WAYLAND_DISPLAY unset)")
                return
            try:
                import matplotlib.pyplot as plt
            except ImportError:
                self._disable("matplotlib is not installed (pip install matplotlib)")
                return
            plt.ion()
            self._fig, ax = plt.subplots(num=self.title)
            ax.set_axis_off()
            self._image = ax.imshow(frame)
        else:
            self._image.set_data(frame)
        import matplotlib.pyplot as plt

        self._fig.canvas.draw_idle()
        plt.pause(0.001)

    def _disable(self, why: str) -> None:
        from gymnasium import logger

        logger.warn(f'render_mode="human" shows nothing: {why}; use render_mode="rgb_array" for frames')
        self._disabled = True

    def close(self) -> None:
        """Close the window, if any."""
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
