"""The animation: frame count, size, frames that change, the payload once landed, colours."""

import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from ddmr.analysis.animate import Animation, frame_times, robot_outline, write_animation
from ddmr.analysis.report import PAYLOAD_COLOR
from ddmr.analysis.results import load_results
from ddmr.cli import main


def _green_pixels(rgb) -> int:
    target = np.array([int(PAYLOAD_COLOR[i:i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(rgb.astype(int) - target).sum(axis=-1) < 30).sum())


def test_frame_times():
    assert frame_times(3.0, 10, 1.5).size == 21                # floor(3 * 10 / 1.5) + 1
    assert frame_times(3.0, 10, 1.0)[-1] == pytest.approx(3.0)
    assert frame_times(2.95, 10, 1.0).size == 30               # the last frame is at or before the end
    for fps, speed in ((0, 1.0), (2.5, 1.0), (True, 1.0), (10, 0.0), (10, float("nan")), (10, float("inf"))):
        with pytest.raises(ValueError, match="fps|speed"):
            frame_times(1.0, fps, speed)


def test_robot_outline_is_a_robot():
    s = robot_outline(0.10, 0.275, 0.12)
    # the wheels sit on the axle at y = -L (right) and +L (left), 2R long, outside the chassis
    assert s["wheel_R"][:, 1].mean() == pytest.approx(-0.275) and s["wheel_L"][:, 1].mean() == pytest.approx(0.275)
    assert np.ptp(s["wheel_R"][:, 0]) == pytest.approx(0.2)
    assert s["chassis"][:, 1].max() < s["wheel_L"][:, 1].min()
    # the centre of mass is inside the chassis, the arrow points forward past the front
    assert s["chassis"][:, 0].min() < 0.12 < s["chassis"][:, 0].max()
    assert s["arrow"][:, 0].max() > s["chassis"][:, 0].max()


def test_gif_frame_count_size_and_change(short_runs, tmp_path):
    runs = load_results(short_runs).runs
    anim = Animation(runs, fps=10, speed=1.5)
    ticks = []
    out = write_animation(anim, tmp_path / "clip.gif", progress=ticks.append)
    assert sum(ticks) == len(anim) == 21
    with Image.open(out) as im:
        assert im.size == (960, 540) and im.n_frames == 21
        assert im.info["duration"] == 100 and im.info["loop"] == 0
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB")))
    for a, b in zip(frames, frames[1:]):
        assert (a != b).any(axis=-1).sum() > 500               # every frame moves something
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_payload_appears_when_it_lands(short_runs):
    runs = load_results(short_runs).runs
    anim = Animation(runs, fps=10, speed=1.0)
    before, after = anim.frame(1.4), anim.frame(1.6)           # it lands at 1.5 s
    boxes = [box for art in anim.robots for _, box, _ in art["payloads"]]
    assert len(boxes) == 2 and all(b.get_visible() for b in boxes)
    assert "1 kg payload on short-pid since 1.5 s" in anim.event.get_text()
    anim.frame(1.4)
    assert not any(b.get_visible() for b in boxes) and anim.event.get_text() == ""
    # two green boxes on the chassis: far more payload-green pixels than the legend's swatch
    assert _green_pixels(after) > _green_pixels(before) + 400


def test_runs_get_distinct_colours_and_a_legend(short_runs):
    runs = load_results(short_runs).runs
    anim = Animation(runs, fps=5)
    assert len(set(anim.colors)) == 2
    assert [a["outline"].get_edgecolor() for a in anim.robots][0] != anim.robots[1]["outline"].get_edgecolor()
    texts = [t.get_text() for t in anim.legend.get_texts()]
    assert texts[:2] == ["short-pid", "short-smc"] and "reference point" in texts
    anim.frame(2.0)
    assert anim.clock.get_text().strip() == "t =  2.00 s"
    # the robot is drawn at its logged pose: the chassis' centre lies on the run's path
    x, y = runs[0].signals["x"], runs[0].signals["y"]
    k = int(np.argmin(np.abs(runs[0].t_s - 2.0)))
    ax_x, ax_y = anim.robots[0]["axle"].get_data()           # from one wheel's centre to the other's
    assert (np.mean(ax_x), np.mean(ax_y)) == pytest.approx((x[k], y[k]), abs=1e-9)
    assert np.hypot(np.ptp(ax_x), np.ptp(ax_y)) == pytest.approx(2 * 0.275)


def test_mp4_frame_count_and_size(short_runs, tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    runs = load_results(short_runs).runs
    out = write_animation(Animation(runs, fps=10, speed=3.0), tmp_path / "clip.mp4")
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    frames = [np.frombuffer(f, np.uint8).reshape(540, 960, 3) for f in reader]
    assert tuple(meta["size"]) == (960, 540) and len(frames) == 11
    assert (frames[0] != frames[-1]).any()


def test_animate_cli(short_runs, tmp_path, capsys):
    out = tmp_path / "a.gif"
    assert main(["animate", *map(str, short_runs), "--out", str(out), "--fps", "5", "--speed", "3"]) == 0
    assert "wrote" in capsys.readouterr().out
    with Image.open(out) as im:
        assert im.n_frames == 6


@pytest.mark.parametrize("args, message", [
    (["--fps", "0"], "--fps must be an integer > 0, got 0"),
    (["--fps", "2.5"], "invalid int value: '2.5'"),
    (["--speed", "0"], "--speed must be finite and > 0, got 0.0"),
    (["--speed", "inf"], "--speed must be finite and > 0, got inf"),
    (["--speed", "fast"], "not a number: 'fast'"),
    (["--out", "OUT.avi"], "--out must end in .gif or .mp4"),
])
def test_animate_bad_input_is_one_line_exit_2_no_output(short_runs, tmp_path, args, message):
    args = [a.replace("OUT", str(tmp_path / "clip")) for a in args]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "clip.gif")]
    res = subprocess.run([sys.executable, "-m", "ddmr.cli", "animate", str(short_runs[0]), *args],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("ddmr: error: ") and message in res.stderr
    assert list(tmp_path.iterdir()) == []


def test_animate_missing_directory(tmp_path, capsys):
    assert main(["animate", str(tmp_path / "nope"), "--out", str(tmp_path / "a.gif")]) == 2
    assert f"{tmp_path / 'nope'}: no such results directory" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_mp4_without_imageio_ffmpeg_names_the_fix(short_runs, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)      # as if not installed
    assert main(["animate", str(short_runs[0]), "--out", str(tmp_path / "a.mp4")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'ddmr[video]'" in err
    assert list(tmp_path.iterdir()) == []
