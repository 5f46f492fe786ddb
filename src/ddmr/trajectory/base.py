"""Reference trajectories: a planar path with its time law.

Every trajectory only says where the reference point is and its first three time
derivatives. The pose and the feed-forward follow from differential flatness (SPEC §2)::

    θ_r = atan2(ẏ, ẋ)      v_r = √(ẋ² + ẏ²)      ω_r = (ẋ ÿ − ẏ ẍ) / v_r²

and, differentiated once more, ``v̇_r`` and ``ω̇_r`` for controllers that need them.
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import numpy as np

REF_LABELS = ("x_r", "y_r", "theta_r", "v_r", "omega_r", "v_dot_r", "omega_dot_r")


class FlatOutputs(NamedTuple):
    """Position of the reference point and its time derivatives, each an array like ``t``."""

    x: np.ndarray
    y: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    ddx: np.ndarray
    ddy: np.ndarray
    dddx: np.ndarray
    dddy: np.ndarray


class Trajectory(abc.ABC):
    """A reference trajectory. Subclasses implement :meth:`flat_outputs` only."""

    @abc.abstractmethod
    def flat_outputs(self, t_s: np.ndarray) -> FlatOutputs:
        """Position [m] and its first three time derivatives at times ``t_s`` [s]."""

    def sample(self, t_s) -> np.ndarray:
        """Reference at times ``t_s`` [s]: array ``(..., 7)`` with columns :data:`REF_LABELS`.

        Raises
        ------
        ValueError
            Where the reference speed is zero (the heading is then undefined).
        """
        t = np.asarray(t_s, dtype=float)
        f = self.flat_outputs(t)
        speed2 = f.dx ** 2 + f.dy ** 2
        if np.any(speed2 <= 1e-18):
            raise ValueError(f"{type(self).__name__}: the reference speed is zero at some time in "
                             "`t_s`; the heading and ω_r are undefined there.")
        speed = np.sqrt(speed2)
        cross = f.dx * f.ddy - f.dy * f.ddx
        dot = f.dx * f.ddx + f.dy * f.ddy
        out = np.empty(t.shape + (7,))
        out[..., 0] = f.x
        out[..., 1] = f.y
        out[..., 2] = np.arctan2(f.dy, f.dx)
        out[..., 3] = speed
        out[..., 4] = cross / speed2
        out[..., 5] = dot / speed
        out[..., 6] = (f.dx * f.dddy - f.dy * f.dddx) / speed2 - 2.0 * cross * dot / speed2 ** 2
        return out


def _const(value, like):
    return np.full_like(like, value, dtype=float)
