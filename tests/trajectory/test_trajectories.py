"""Reference trajectories: each feed-forward column against finite differences of the columns
it derives from (θ_r, v_r from the sampled positions; ω_r from θ_r; v̇_r from v_r; ω̇_r from
ω_r), closed forms for the simple shapes, and validation. Waypoints: test_waypoints.py."""

import math

import numpy as np
import pytest

import ddmr
from ddmr import Circle, FigureEight, Line, SineThenLine

H = 1e-4       # central-difference step [s]

SMOOTH = {
    "sine-part": (SineThenLine(), (0.05, 2 * math.pi - 0.05)),
    "line-part": (SineThenLine(), (2 * math.pi + 0.05, 20.0)),
    "sine-scaled": (SineThenLine(amplitude_m=0.6, x_speed_m_s=1.7), (0.05, 6.0)),
    "line": (Line(x0_m=1.0, y0_m=-2.0, heading_rad=2.5, speed_m_s=1.3), (0.0, 10.0)),
    "circle": (Circle(radius_m=2.0, speed_m_s=1.5, cx_m=1.0, cy_m=-1.0, phase_rad=0.3), (0.0, 15.0)),
    "circle-cw": (Circle(radius_m=0.7, speed_m_s=0.4, clockwise=True), (0.0, 15.0)),
    "figure-eight": (FigureEight(size_m=2.0, period_s=12.0, cx_m=0.5), (0.0, 24.0)),
}


def fd(f, t):
    """2nd-order central difference of a function of t (vectorised)."""
    return (f(t + H) - f(t - H)) / (2 * H)


def _times(span, n=400, seed=0):
    rng = np.random.default_rng(seed)
    return np.sort(rng.uniform(span[0] + 2 * H, span[1] - 2 * H, n))


@pytest.mark.parametrize("name", list(SMOOTH))
def test_feed_forward_matches_finite_differences(name):
    traj, span = SMOOTH[name]
    t = _times(span)
    r = traj.sample(t)
    xdot = fd(lambda tt: traj.sample(tt)[:, 0], t)
    ydot = fd(lambda tt: traj.sample(tt)[:, 1], t)
    # Tolerances: truncation h² f'''/6 with h = 1e-4 and |f'''| <= ~10 here: ~2e-8; rounding
    # ~1e-16 |x| / h <= ~2e-11 (|x| <= 20). Measured worst: 5.9e-8 (ω̇_r of the figure-eight,
    # |ω̇_r| up to 1.9); 1e-6 (in each column's units) leaves a 17x margin.
    tol = 1e-6
    assert r[:, 2] == pytest.approx(np.arctan2(ydot, xdot), abs=tol)
    assert r[:, 3] == pytest.approx(np.hypot(xdot, ydot), abs=tol)
    wd = (np.unwrap(traj.sample(t + H)[:, 2] - traj.sample(t - H)[:, 2] + math.pi) - math.pi) / (2 * H)
    assert r[:, 4] == pytest.approx(wd, abs=tol)
    assert r[:, 5] == pytest.approx(fd(lambda tt: traj.sample(tt)[:, 3], t), abs=tol)
    assert r[:, 6] == pytest.approx(fd(lambda tt: traj.sample(tt)[:, 4], t), abs=tol)


def test_sine_then_line_closed_form():
    """x = t, y = sin t: θ = atan(cos t), v = √(1 + cos² t), ω = −sin t/(1 + cos² t);
    after 2π: the x axis at 1 m/s. The transition steps θ from π/4 to 0 and v from √2 to 1."""
    traj = SineThenLine()
    t = np.linspace(0.0, 2 * math.pi, 200)
    r = traj.sample(t)
    assert r[:, 0] == pytest.approx(t, abs=1e-15)
    assert r[:, 1] == pytest.approx(np.sin(t), abs=1e-15)
    assert r[:, 2] == pytest.approx(np.arctan(np.cos(t)), abs=1e-14)
    assert r[:, 3] == pytest.approx(np.sqrt(1 + np.cos(t) ** 2), abs=1e-14)
    assert r[:, 4] == pytest.approx(-np.sin(t) / (1 + np.cos(t) ** 2), abs=1e-14)
    after = traj.sample(np.linspace(2 * math.pi + 1e-9, 20.0, 50))
    assert np.array_equal(after[:, 1:], np.tile([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], (50, 1)))
    before, past = traj.sample([2 * math.pi, 2 * math.pi + 1e-9])
    assert before[2] == pytest.approx(math.pi / 4, abs=1e-12) and past[2] == 0.0
    assert before[3] == pytest.approx(math.sqrt(2), abs=1e-12) and past[3] == 1.0
    assert abs(before[1]) < 1e-15            # the position itself is continuous (sin 2π = 0)


@pytest.mark.parametrize("clockwise", [False, True])
def test_circle_closed_form(clockwise):
    c = Circle(radius_m=2.5, speed_m_s=1.2, cx_m=-1.0, cy_m=0.5, phase_rad=1.0, clockwise=clockwise)
    t = np.linspace(0.0, 20.0, 300)
    r = c.sample(t)
    assert np.hypot(r[:, 0] + 1.0, r[:, 1] - 0.5) == pytest.approx(2.5, abs=1e-14)
    assert r[:, 3] == pytest.approx(1.2, abs=1e-14)
    sign = -1.0 if clockwise else 1.0
    assert r[:, 4] == pytest.approx(sign * 1.2 / 2.5, abs=1e-14)            # ω_r = ± v_r / radius
    assert np.all(r[:, 5:] == pytest.approx(0.0, abs=1e-14))
    # heading is tangent: perpendicular to the radius, turning the right way
    radial = np.stack([r[:, 0] + 1.0, r[:, 1] - 0.5], axis=1)
    tangent = np.stack([np.cos(r[:, 2]), np.sin(r[:, 2])], axis=1)
    assert np.einsum("ij,ij->i", radial, tangent) == pytest.approx(0.0, abs=1e-13)
    cross = radial[:, 0] * tangent[:, 1] - radial[:, 1] * tangent[:, 0]
    assert np.all(np.sign(cross) == sign)
    # starts at phase_rad on the circle
    assert r[0, :2] == pytest.approx([-1.0 + 2.5 * math.cos(1.0), 0.5 + 2.5 * math.sin(1.0)], abs=1e-14)


def test_line_closed_form():
    ln = Line(x0_m=1.0, y0_m=-2.0, heading_rad=-2.0, speed_m_s=0.8)
    t = np.linspace(0.0, 10.0, 50)
    r = ln.sample(t)
    assert r[:, 0] == pytest.approx(1.0 + 0.8 * math.cos(-2.0) * t, abs=1e-14)
    assert r[:, 1] == pytest.approx(-2.0 + 0.8 * math.sin(-2.0) * t, abs=1e-14)
    assert r[:, 2] == pytest.approx(-2.0, abs=1e-15)
    assert r[:, 3] == pytest.approx(0.8, abs=1e-15)
    assert np.all(r[:, 4:] == 0.0)


def test_figure_eight_shape():
    """Gerono lemniscate x = a sin φ, y = (a/2) sin 2φ = x cos φ, so its implicit equation
    is a² y² = x² (a² − x²)."""
    a = 2.0
    f = FigureEight(size_m=a, period_s=10.0)
    r = f.sample(np.linspace(0.0, 10.0, 401))
    x, y = r[:, 0], r[:, 1]
    # y = a sin φ cos φ = x cos φ  ⇒  a² y² = x² (a² − x²)
    assert (a ** 2) * y ** 2 == pytest.approx(x ** 2 * (a ** 2 - x ** 2), abs=1e-13)
    assert r[0, 2] == pytest.approx(math.pi / 4, abs=1e-15)                  # dy/dx = 1 at φ = 0
    assert np.min(r[:, 3]) > 0.0                                              # never stops
    assert r[-1, :2] == pytest.approx(r[0, :2], abs=1e-13)                     # one lap per period


@pytest.mark.parametrize("cls, field, bad", [
    (Line, "speed_m_s", 0.0), (Line, "heading_rad", math.nan), (Line, "x0_m", math.inf),
    (Circle, "radius_m", -1.0), (Circle, "speed_m_s", 0.0), (Circle, "cx_m", math.nan),
    (Circle, "phase_rad", math.inf),
    (FigureEight, "size_m", 0.0), (FigureEight, "period_s", -2.0), (FigureEight, "cy_m", math.nan),
    (SineThenLine, "amplitude_m", 0.0), (SineThenLine, "x_speed_m_s", math.nan),
    (SineThenLine, "switch_time_s", -1.0)])
def test_trajectory_parameter_validation(cls, field, bad):
    with pytest.raises(ValueError, match=f"`{field}`"):
        cls(**{field: bad})


def test_sample_shape_and_labels():
    r = SineThenLine().sample(np.zeros((3, 4)))
    assert r.shape == (3, 4, 7)
    assert ddmr.trajectory.REF_LABELS == ("x_r", "y_r", "theta_r", "v_r", "omega_r",
                                          "v_dot_r", "omega_dot_r")
