"""Reference trajectories: a planar path with its time law.

Every trajectory only says where the reference point is and its first three time
derivatives. The pose and the feed-forward follow from differential flatness (SPEC §2)::

    θ_r = atan2(ẏ, ẋ)      v_r = √(ẋ² + ẏ²)      ω_r = (ẋ ÿ − ẏ ẍ) / v_r²

and, differentiated once more, ``v̇_r`` and ``ω̇_r`` for controllers that need them.

Where the reference is at rest (``v_r = 0``) the velocity gives no heading. A trajectory
that can stop says which way its path points there (:meth:`Trajectory.path_tangent`);
one that cannot is refused at zero speed.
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
    """A reference trajectory. Subclasses implement :meth:`flat_outputs`; one that comes to
    rest also implements :meth:`path_tangent` (and says when in :attr:`end_time_s`)."""

    @abc.abstractmethod
    def flat_outputs(self, t_s: np.ndarray) -> FlatOutputs:
        """Position [m] and its first three time derivatives at times ``t_s`` [s]."""

    @property
    def end_time_s(self) -> float | None:
        """When the reference comes to rest for good [s]; None for one that never ends."""
        return None

    def path_tangent(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Direction [rad] and signed curvature [1/m] of the path where the reference point
        is at times ``t_s`` [s]: the heading where the reference is at rest.

        The default, None, is for trajectories that never stop: :meth:`sample` then refuses
        zero speed.
        """
        return None

    def sample(self, t_s) -> np.ndarray:
        """Reference at times ``t_s`` [s]: array ``(..., 7)`` with columns :data:`REF_LABELS`.

        Where the speed is zero (``ẋ² + ẏ² <= 1e-18`` m²/s²) the heading is the path's
        tangent (:meth:`path_tangent`), ``v_r = ω_r = 0``, ``v̇_r`` the acceleration along
        that tangent and ``ω̇_r = κ v̇_r`` (``ω_r = κ v_r`` on a path of curvature ``κ``).

        Raises
        ------
        ValueError
            Where the reference speed is zero and the trajectory gives no tangent (the
            heading is then undefined).
        """
        t = np.asarray(t_s, dtype=float)
        f = self.flat_outputs(t)
        speed2 = f.dx ** 2 + f.dy ** 2
        rest = speed2 <= 1e-18
        tangent = None
        if np.any(rest):
            tangent = self.path_tangent(t[rest])
            if tangent is None:
                raise ValueError(f"{type(self).__name__}: the reference speed is zero at some time in "
                                 "`t_s`; the heading and ω_r are undefined there.")
            speed2 = np.where(rest, 1.0, speed2)      # placeholders, replaced below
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
        if tangent is not None:
            heading, curvature = (np.asarray(a, dtype=float) for a in tangent)
            v_dot = f.ddx[rest] * np.cos(heading) + f.ddy[rest] * np.sin(heading)
            out[rest, 2:] = np.stack([heading, np.zeros_like(heading), np.zeros_like(heading),
                                      v_dot, curvature * v_dot], axis=-1)
        return out


def constant_like(value, like):
    return np.full_like(like, value, dtype=float)
