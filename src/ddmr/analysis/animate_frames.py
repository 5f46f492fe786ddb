"""The frames of ``ddmr animate`` (:mod:`ddmr.analysis.animate`, whose docstring says what a
frame shows and at which time): the frame times and their limit, the robot's outline, and
:class:`Animation`, which draws the frames.
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch, Polygon, Rectangle  # noqa: E402

from .report import PAYLOAD_COLOR, color, decimate, diverged_text  # noqa: E402

SIZE_PX = (960, 540)
DPI = 100
_TRAIL_POINTS = 4000
#: The most frames of one clip (16 min 40 s of video at 20 fps).
MAX_FRAMES = 20_000
#: Time to render and encode one 960 x 540 frame [s], for estimates: measured 44 ms (GIF) and
#: 62 ms (MP4) a frame for `ddmr animate` of two 20 s runs (401 frames) on a 2-core Xeon.
SECONDS_PER_FRAME = 0.05
DIVERGED_COLOR = "#8b0000"


def frame_count(duration_s: float, fps: int, speed: float) -> float:
    """How many frames :func:`frame_times` gives, ``⌊duration·fps/speed⌋ + 1``, as a float
    (so that an absurd request is counted, not allocated; ``inf`` when it overflows).

    >>> frame_count(20.0, 20, 1.0), frame_count(20.0, 100000, 0.001)
    (401.0, 2000000001.0)
    """
    n = duration_s * fps / speed
    return float(math.floor(n + 1e-9) + 1) if math.isfinite(n) else math.inf


def _about(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "forever"
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2 * size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.2g} s"


def check_frames(duration_s: float, fps: int, speed: float, max_frames: int = MAX_FRAMES) -> int:
    """The number of frames of a clip of ``duration_s``; ``ValueError`` with the estimate
    (frames, rendering time) if it is more than ``max_frames``.

    >>> check_frames(20.0, 20, 1.0)
    401
    """
    n = frame_count(duration_s, fps, speed)
    if n > max_frames:
        raise ValueError(
            f"{duration_s:g} s of runs make {n:.3g} frames (about {_about(n * SECONDS_PER_FRAME)} to render), more "
            f"than the limit of {max_frames:,} (about {_about(max_frames * SECONDS_PER_FRAME)}); lower fps or raise "
            f"speed: fps/speed at most {max_frames / max(duration_s, 1e-9):.4g} for these runs")
    return int(n)


def frame_times(duration_s: float, fps: int, speed: float) -> np.ndarray:
    """Simulated time of each frame [s]: ``k·speed/fps`` for ``k = 0 … ⌊duration·fps/speed⌋``.

    >>> frame_times(2.0, 10, 1.0).size, frame_times(2.0, 8, 2.0).tolist()
    (21, [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0])
    """
    if not (isinstance(fps, (int, np.integer)) and not isinstance(fps, bool) and fps > 0):
        raise ValueError(f"`fps` must be an integer > 0, got {fps!r}.")
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"`speed` must be finite and > 0, got {speed!r}.")
    return np.arange(int(frame_count(duration_s, fps, speed))) * (speed / fps)


def robot_outline(wheel_radius_m: float, half_track_m: float, com_offset_m: float):
    """Shapes of the robot in its body frame (x forward, y left, origin at the axle midpoint C) [m].

    Returns ``dict(chassis=(N, 2), wheel_R=(4, 2), wheel_L=(4, 2), arrow=(3, 2), arrow_tail=(2, 2),
    payload_at=(x, 0))``: a chassis with a chamfered front between the wheels, two wheels of length
    ``2R`` on the axle at ``y = ∓L``, a heading arrow ahead of the nose, and where the chassis'
    centre of mass is (a payload lands there).
    """
    R, L, d = wheel_radius_m, half_track_m, com_offset_m
    ww = max(0.3 * R, 0.08 * L)                # wheel width
    hw = L - 0.5 * ww - 0.15 * ww              # chassis half-width, clear of the wheels
    reach = max(1.3 * R, 0.55 * L)
    back, front = min(-reach, d - reach), max(reach, d + 0.6 * reach)
    ch = min(0.4 * hw, 0.4 * (front - back))    # chamfered front corners: the front reads as the front
    chassis = np.array([(back, -hw), (front - ch, -hw), (front, -hw + ch), (front, hw - ch), (front - ch, hw),
                        (back, hw)])

    def wheel(y):
        return np.array([(-R, y - ww / 2), (R, y - ww / 2), (R, y + ww / 2), (-R, y + ww / 2)])
    tip = front + 0.9 * reach
    head = 0.35 * reach
    arrow = np.array([(tip, 0.0), (tip - head, 0.45 * head), (tip - head, -0.45 * head)])
    return dict(chassis=chassis, wheel_R=wheel(-L), wheel_L=wheel(L), arrow=arrow,
                arrow_tail=np.array([(0.0, 0.0), (tip - head, 0.0)]), payload_at=(d, 0.0))


def _pose(points: np.ndarray, x: float, y: float, theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return points @ np.array([[c, s], [-s, c]]) + (x, y)


class Animation:
    """The frames of ``runs`` (:class:`ddmr.analysis.results.RunData`) driving.

    Parameters
    ----------
    runs : sequence of RunData
        Overlaid in the report's colours, in this order.
    fps : int
        Frames per second of video [1/s], > 0.
    speed : float
        Simulated seconds per second of video, > 0 (2 = twice as fast as real time).
    size_px : (int, int)
        Width and height of a frame [px], both even (as H.264 needs).
    title : str, optional
        Default: the run labels joined by " vs ".
    max_frames : int
        Raise ``ValueError`` (before any work) if the clip would have more frames.
    """

    def __init__(self, runs, *, fps: int = 20, speed: float = 1.0, size_px=SIZE_PX, title: str | None = None,
                 max_frames: int = MAX_FRAMES):
        self.runs = list(runs)
        if not self.runs:
            raise ValueError("`runs` must hold at least one run.")
        w, h = size_px
        if w % 2 or h % 2 or w < 320 or h < 180:
            raise ValueError(f"`size_px` must be even and at least 320 x 180, got {size_px!r}.")
        self.size_px = (int(w), int(h))
        self.fps, self.speed = fps, float(speed)
        duration = max(r.t_end_s for r in self.runs)
        frame_times(0.0, fps, speed)                 # checks fps and speed
        check_frames(duration, fps, speed, max_frames)
        self.times = frame_times(duration, fps, speed)
        self.colors = [color(i) for i in range(len(self.runs))]
        self.fig = Figure(figsize=(w / DPI, h / DPI), dpi=DPI, facecolor="white")
        self.canvas = FigureCanvasAgg(self.fig)
        self._layout(title or " vs ".join(r.label for r in self.runs))
        self._artists()

    def __len__(self) -> int:
        return len(self.times)

    # -- layout
    def _layout(self, title: str) -> None:
        xs = np.concatenate([np.r_[r.signals["x"], r.signals["x_r"]] for r in self.runs])
        ys = np.concatenate([np.r_[r.signals["y"], r.signals["y_r"]] for r in self.runs])
        pad = 0.6
        self.bounds = (xs.min() - pad, xs.max() + pad, ys.min() - pad, ys.max() + pad)
        bw, bh = self.bounds[1] - self.bounds[0], self.bounds[3] - self.bounds[2]
        W, H = self.size_px
        self.fig.text(0.5, 0.985, title, ha="center", va="top", fontsize=12, weight="bold")
        if bw / bh > 2.5:            # a long path: overview as a strip on top, legend beside it
            over = [0.06, 0.72, 0.64, 0.19]
            main = [0.06, 0.04, 0.92, 0.65]
            self.legend_at = (0.72, 0.94)
        else:                        # a compact path: overview at the right, legend below it
            over = [0.71, 0.40, 0.27, 0.50]
            main = [0.06, 0.04, 0.62, 0.87]
            self.legend_at = (0.71, 0.37)
        self.ax_over = self.fig.add_axes(over)
        self.ax = self.fig.add_axes(main)
        for ax in (self.ax, self.ax_over):
            ax.set_aspect("equal", adjustable="box")
            ax.tick_params(labelsize=7, length=2, pad=1)
            ax.grid(True, alpha=0.25, lw=0.6)
        self.ax_over.set_xlim(self.bounds[0], self.bounds[1])
        self.ax_over.set_ylim(self.bounds[2], self.bounds[3])
        self.ax_over.set_title("whole path (box: the view)", fontsize=8, pad=2, loc="left")
        self.ax.set_xlabel("x [m]", fontsize=8, labelpad=1)
        self.ax.set_ylabel("y [m]", fontsize=8, labelpad=1)
        self.ax.xaxis.set_label_coords(0.995, 0.035)
        self.ax.xaxis.label.set_ha("right")
        # the view: wide enough for the robots' spread and a margin, for the whole clip
        px_w, px_h = main[2] * W, main[3] * H
        self.view_aspect = px_h / px_w
        spread_w = 0.0
        for t in self.times[:: max(1, len(self.times) // 400)]:
            pts = np.array([self._sample(r, t)[:2] for r in self.runs])
            spread_w = max(spread_w, np.ptp(pts[:, 0]), np.ptp(pts[:, 1]) / self.view_aspect)
        size = max(14 * max(float(r.scenario.get("robot", {}).get("half_track_m", 0.275)) for r in self.runs), 3.0)
        self.view_w = min(max(size, spread_w + 2.0), max(bw, bh / self.view_aspect))

    # -- artists, created once and updated per frame
    def _artists(self) -> None:
        ax, over = self.ax, self.ax_over
        refs = []
        self.robots = []
        for i, r in enumerate(self.runs):
            xr, yr = r.signals["x_r"], r.signals["y_r"]
            if not any(len(xr) == len(a) and np.array_equal(xr, a) for a in refs):
                refs.append(xr)
                idx = decimate(len(xr))
                for a in (ax, over):
                    a.plot(xr[idx], yr[idx], color="black", ls="--", lw=1.0 if a is ax else 0.8, zorder=1)
            robot = self.robot_geometry(r)
            c = self.colors[i]
            step = max(1, len(r.t_s) // _TRAIL_POINTS)
            art = dict(
                run=r, shape=robot, trail_idx=np.arange(0, len(r.t_s), step),
                trail=ax.plot([], [], color=c, lw=2.0, alpha=0.9, zorder=3)[0],
                trail_over=over.plot([], [], color=c, lw=1.3, zorder=3)[0],
                dot_over=over.plot([], [], "o", color=c, ms=4, zorder=5)[0],
                error=ax.plot([], [], color=c, lw=0.9, ls=":", zorder=4)[0],
                ref=ax.plot([], [], "o", mfc="white", mec="black", mew=1.6, ms=7, zorder=8)[0],
                chassis=ax.add_patch(Polygon(robot["chassis"], closed=True, fc=c, ec=c, alpha=0.45, lw=0, zorder=5)),
                outline=ax.add_patch(Polygon(robot["chassis"], closed=True, fill=False, ec=c, lw=2.0, zorder=6)),
                wheels=[ax.add_patch(Polygon(robot[k], closed=True, fc="#222222", ec="#222222", zorder=6))
                        for k in ("wheel_R", "wheel_L")],
                axle=ax.plot([], [], color="#222222", lw=1.0, zorder=5)[0],
                arrow_tail=ax.plot([], [], color=c, lw=2.2, zorder=7, solid_capstyle="butt")[0],
                arrow=ax.add_patch(Polygon(robot["arrow"], closed=True, fc=c, ec=c, zorder=7)),
                payloads=[(p, ax.add_patch(Polygon(np.zeros((4, 2)), closed=True, fc=PAYLOAD_COLOR, ec="#145214",
                                                   lw=1.5, zorder=9, visible=False)),
                           ax.text(0, 0, f"{p['mass_kg']:g} kg", fontsize=8, color="white", weight="bold",
                                   ha="center", va="center", zorder=10, visible=False, clip_on=True))
                          for p in r.payloads],
                cross=ax.plot([], [], "X", ms=16, mfc=DIVERGED_COLOR, mec="white", mew=1.5, zorder=11)[0])
            self.robots.append(art)
        self.view_box = over.add_patch(Rectangle((0, 0), 1, 1, fill=False, ec="0.3", lw=1.0, zorder=6))
        self.clock = ax.text(0.012, 0.975, "", transform=ax.transAxes, fontsize=15, weight="bold",
                             va="top", ha="left", family="monospace", zorder=12,
                             bbox=dict(fc="white", ec="0.7", alpha=0.85, boxstyle="round,pad=0.3"))
        self.event = ax.text(0.012, 0.03, "", transform=ax.transAxes, fontsize=9, color="#145214",
                             va="bottom", ha="left", zorder=12,
                             bbox=dict(fc="white", ec="none", alpha=0.8, boxstyle="round,pad=0.2"))
        self.alert = ax.text(0.988, 0.08, "", transform=ax.transAxes, fontsize=10, color=DIVERGED_COLOR,
                             weight="bold", va="bottom", ha="right", zorder=12,
                             bbox=dict(fc="white", ec=DIVERGED_COLOR, alpha=0.9, boxstyle="round,pad=0.3"))
        handles = [Patch(fc=c, ec=c, alpha=0.7, label=r.label if r.diverged_at_s is None
                         else f"{r.label}\n(diverged at t = {r.diverged_at_s:.4g} s)")
                   for c, r in zip(self.colors, self.runs)]
        handles += [Line2D([], [], color="black", ls="--", lw=1.0, label="reference path"),
                    Line2D([], [], ls="", marker="o", mfc="white", mec="black", mew=1.6, label="reference point")]
        if any(r.payloads for r in self.runs):
            handles.append(Patch(fc=PAYLOAD_COLOR, ec="#145214", label="payload (once landed)"))
        self.legend = self.fig.legend(handles=handles, loc="upper left", bbox_to_anchor=self.legend_at, fontsize=8,
                                      ncol=2 if len(handles) > 7 else 1, frameon=False)
        # blitting: everything outside the view that moves is drawn per frame on a saved background
        self._moving_over = [self.view_box] + [a[k] for a in self.robots for k in ("trail_over", "dot_over")]
        for artist in (self.ax, *self._moving_over):
            artist.set_animated(True)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)

    def robot_geometry(self, run) -> dict:
        robot = run.scenario.get("robot", {})
        return robot_outline(float(robot.get("wheel_radius_m", 0.10)), float(robot.get("half_track_m", 0.275)),
                             float(robot.get("com_offset_m", 0.12)))

    @staticmethod
    def _sample(run, t: float):
        k = min(int(np.searchsorted(run.t_s, t - 0.5 * run.control_period_s)), len(run.t_s) - 1)
        s = run.signals
        return s["x"][k], s["y"][k], s["theta"][k], s["x_r"][k], s["y_r"][k], k

    # -- one frame
    def update(self, t: float) -> None:
        """Move every artist to simulated time ``t`` [s]."""
        centre = []
        landed = []
        diverged = []
        labels_at = []              # one "1 kg" label where several robots' payloads overlap
        for art in self.robots:
            r, shape = art["run"], art["shape"]
            x, y, th, xr, yr, k = self._sample(r, t)
            centre.append((x, y))
            tr = art["trail_idx"][art["trail_idx"] <= k]
            tx, ty = np.r_[r.signals["x"][tr], x], np.r_[r.signals["y"][tr], y]
            art["trail"].set_data(tx, ty)
            art["trail_over"].set_data(tx, ty)
            art["dot_over"].set_data([x], [y])
            art["error"].set_data([x, xr], [y, yr])
            art["ref"].set_data([xr], [yr])
            for key in ("chassis", "outline"):
                art[key].set_xy(_pose(shape["chassis"], x, y, th))
            for patch, key in zip(art["wheels"], ("wheel_R", "wheel_L")):
                patch.set_xy(_pose(shape[key], x, y, th))
            axle = _pose(np.array([shape["wheel_R"].mean(0), shape["wheel_L"].mean(0)]), x, y, th)
            art["axle"].set_data(axle[:, 0], axle[:, 1])
            tail = _pose(shape["arrow_tail"], x, y, th)
            art["arrow_tail"].set_data(tail[:, 0], tail[:, 1])
            art["arrow"].set_xy(_pose(shape["arrow"], x, y, th))
            for p, box, label in art["payloads"]:
                on = r.t_s[k] >= p["time_s"]
                box.set_visible(on)
                label.set_visible(False)
                if on:
                    side = 0.55 * (shape["chassis"][:, 1].max())
                    cx = shape["payload_at"][0] + p["offset_m"]
                    sq = np.array([(cx - side / 2, -side / 2), (cx + side / 2, -side / 2),
                                   (cx + side / 2, side / 2), (cx - side / 2, side / 2)])
                    box.set_xy(_pose(sq, x, y, th))
                    at = _pose(np.array([(cx, 0.0)]), x, y, th)[0]
                    if all(np.hypot(*(at - q)) > side for q in labels_at):
                        label.set_position(at)
                        label.set_visible(True)
                        labels_at.append(at)
                    landed.append(f"{p['mass_kg']:g} kg payload on {r.label} since {p['time_s']:g} s")
            gone = r.diverged_at_s is not None and t >= r.diverged_at_s - 1e-9
            art["cross"].set_data([x] if gone else [], [y] if gone else [])
            if gone:
                diverged.append(diverged_text(r))
        cx, cy = np.mean(centre, axis=0)
        vw, vh = self.view_w, self.view_w * self.view_aspect
        self.ax.set_xlim(cx - vw / 2, cx + vw / 2)
        self.ax.set_ylim(cy - vh / 2, cy + vh / 2)
        self.view_box.set_bounds(cx - vw / 2, cy - vh / 2, vw, vh)
        self.clock.set_text(f"t = {t:5.2f} s" + (f"  (×{self.speed:g})" if self.speed != 1 else ""))
        self.event.set_text("\n".join(landed))
        self.alert.set_text("\n".join(diverged))
        self.alert.set_visible(bool(diverged))

    def frame(self, t: float) -> np.ndarray:
        """The frame at simulated time ``t`` [s], ``(height, width, 3)`` uint8 RGB."""
        self.update(t)
        self.canvas.restore_region(self._background)
        self.fig.draw_artist(self.ax)          # the view moves with the robots: drawn whole
        for artist in self._moving_over:
            self.ax_over.draw_artist(artist)
        rgba = np.asarray(self.canvas.buffer_rgba())
        return rgba[..., :3].copy()

    def frames(self):
        """Every frame of the clip, in order (a generator of RGB arrays)."""
        for t in self.times:
            yield self.frame(float(t))
