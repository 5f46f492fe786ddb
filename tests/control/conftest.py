"""What the tests of the tracking laws' command derivatives share (the ``derivatives``
fixture): the paper's sine in closed form, the robot's exact arc, a fourth-order central
difference, and the motions on which each law's v̇_c, ω̇_c are checked against the
difference of its v_c, ω_c."""

import math
import types

import pytest


def sine_reference(t, backwards=False):
    """The paper's sine x_r = t, y_r = sin t (SPEC §2) in closed form: (x_r, y_r, θ_r, v_r,
    ω_r, v̇_r, ω̇_r). With ẋ = 1, ẏ = cos t, ÿ = −sin t: v_r = √(1 + cos² t), ω_r = −sin t /
    (1 + cos² t), v̇_r = −sin t cos t / v_r, ω̇_r = −cos t (3 − cos² t)/(1 + cos² t)².
    ``backwards``: the same path driven in reverse gear (θ_r + π, −v_r, −v̇_r; ω_r is the
    heading's rate either way)."""
    s, c = math.sin(t), math.cos(t)
    vr = math.sqrt(1.0 + c * c)
    ref = [t, s, math.atan2(c, 1.0), vr, -s / (1.0 + c * c), -s * c / vr, -c * (3.0 - c * c) / (1.0 + c * c) ** 2]
    if backwards:
        ref[2] += math.pi if ref[2] <= 0.0 else -math.pi
        ref[3], ref[5] = -ref[3], -ref[5]
    return tuple(ref)


def arc(pose0, v, w, t):
    """The robot's pose after time ``t`` at constant (v, ω), exactly (ω ≠ 0)."""
    x0, y0, th0 = pose0
    th = th0 + w * t
    return x0 + v / w * (math.sin(th) - math.sin(th0)), y0 - v / w * (math.cos(th) - math.cos(th0)), th


def d4(f, t, h):
    """Fourth-order central difference of f at t."""
    return (f(t - 2 * h) - 8 * f(t - h) + 8 * f(t + h) - f(t + 2 * h)) / (12 * h)


# (t₀ on the sine, robot offset (dx, dy) from the reference, heading offset, robot's v, ω).
# A zero heading offset starts the heading error at 0: the stencil crosses e_θ = 0 (and
# Ramsete's series branch of sinc).
MOTIONS = [(0.5, (0.05, -0.03), 0.1, 1.1, 0.4), (1.6, (-0.2, 0.1), -0.6, 0.7, -1.3),
           (3.0, (0.0, 0.02), 0.0, 1.3, 0.9), (4.4, (0.3, 0.3), 1.2, -0.4, 2.0),
           (5.5, (-0.01, 0.0), 0.0, 1.0, -0.2)]


def motions(law, backwards, h=1e-3):
    """For each of :data:`MOTIONS`: ``(now, d_vc, d_wc, d_eth, omega_r − ω)``: the compiled
    ``law(pose, v, ω, ref)``'s output at t₀ and the central differences of its v_c, ω_c and
    e_θ along the robot's exact arc and the closed-form reference."""
    for t0, (dx, dy), dth, v, w in MOTIONS:
        r0 = sine_reference(t0, backwards)
        pose0 = (r0[0] + dx, r0[1] + dy, r0[2] + dth)

        def out(t, pose0=pose0, v=v, w=w):
            return law(arc(pose0, v, w, t - t0), v, w, sine_reference(t, backwards))

        yield (out(t0), d4(lambda t: out(t)[3], t0, h), d4(lambda t: out(t)[4], t0, h),
               d4(lambda t: out(t)[2], t0, h), r0[4] - w)


@pytest.fixture(scope="session")
def derivatives():
    """``sine_reference``, ``arc``, ``d4``, ``MOTIONS`` and ``motions`` of this file."""
    return types.SimpleNamespace(sine_reference=sine_reference, arc=arc, d4=d4, MOTIONS=MOTIONS, motions=motions)
