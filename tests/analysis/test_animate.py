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


def test_gif_is_written_while_it_renders_and_decodes_as_pillows_own(short_runs, tmp_path):
    # Pillow's save(save_all=True) keeps every frame until the end (0.5 MB each: 20,000 frames
    # would be 10 GB); the GIF must instead grow on disk frame by frame.
    from PIL import Image as PILImage
    runs = load_results(short_runs).runs
    anim = Animation(runs, fps=10, speed=1.0)
    partial = tmp_path / ".clip.gif.partial"
    sizes = []
    write_animation(anim, tmp_path / "clip.gif", progress=lambda n: sizes.append(partial.stat().st_size))
    assert len(sizes) == len(anim) == 31
    assert all(b > a for a, b in zip(sizes[2:], sizes[3:]))      # past the write buffer: every frame
    assert sizes[len(sizes) // 2] < 0.7 * (tmp_path / "clip.gif").stat().st_size
    # the same pictures as Pillow's writer gives for the same palette-mapped frames
    probe = np.concatenate([anim.frame(float(anim.times[-1])), anim.frame(float(anim.times[0]))])
    palette = PILImage.fromarray(probe).quantize(colors=255, method=PILImage.Quantize.MEDIANCUT)
    frames = [PILImage.fromarray(f).quantize(palette=palette, dither=PILImage.Dither.NONE) for f in anim.frames()]
    frames[0].save(tmp_path / "ref.gif", save_all=True, append_images=frames[1:], loop=0, duration=100,
                   optimize=False, disposal=1)
    with Image.open(tmp_path / "clip.gif") as ours, Image.open(tmp_path / "ref.gif") as ref:
        assert ours.n_frames == ref.n_frames == 31 and ours.info["loop"] == 0 and ours.info["duration"] == 100
        for k in range(ours.n_frames):
            ours.seek(k)
            ref.seek(k)
            assert np.array_equal(np.asarray(ours.convert("RGB")), np.asarray(ref.convert("RGB"))), k


def test_gif_decodes_in_ffmpeg_too(short_runs, tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    out = write_animation(Animation(load_results(short_runs).runs, fps=5, speed=1.5), tmp_path / "clip.gif")
    reader = imageio_ffmpeg.read_frames(str(out))
    next(reader)
    frames = [np.frombuffer(f, np.uint8).reshape(540, 960, 3) for f in reader]
    with Image.open(out) as im:
        im.seek(im.n_frames - 1)
        assert len(frames) == im.n_frames == 11
        assert np.array_equal(frames[-1], np.asarray(im.convert("RGB")))


def test_too_many_frames_are_refused_before_any_work(short_runs, tmp_path, capsys):
    from ddmr.analysis.animate import MAX_FRAMES, SECONDS_PER_FRAME, check_frames
    assert MAX_FRAMES == 20_000 and SECONDS_PER_FRAME == 0.05
    runs = load_results(short_runs).runs
    with pytest.raises(ValueError, match=r"3 s of runs make 3e\+08 frames \(about 174 days to render\), more than "
                                         r"the limit of 20,000 \(about 16.7 min\)"):
        Animation(runs, fps=100_000, speed=0.001)              # 3e8 frames: not even their times are made
    assert check_frames(19_999.0, 1, 1.0) == 20_000               # the limit itself is allowed
    with pytest.raises(ValueError, match="make 2e\\+04 frames"):
        check_frames(20_000.0, 1, 1.0)
    out = tmp_path / "a.gif"
    assert main(["animate", *map(str, short_runs), "--out", str(out), "--fps", "100000", "--speed", "0.001"]) == 2
    err = capsys.readouterr().err
    assert err == ("ddmr: error: --fps 100000 --speed 0.001: 3 s of runs make 3e+08 frames (about 174 days to "
                   "render), more than the limit of 20,000 (about 16.7 min); lower fps or raise speed: fps/speed at "
                   "most 6667 for these runs\n")
    assert list(tmp_path.iterdir()) == []
    assert main(["animate", str(short_runs[0]), "--out", str(out), "--speed", "1e-300"]) == 2
    assert "make 6e+301 frames (about " in capsys.readouterr().err


@pytest.mark.parametrize("command, name", [("animate", "a.gif"), ("report", "r.html")])
def test_unwritable_outputs_are_refused_before_reading_anything(tmp_path, capsys, monkeypatch, command, name):
    import os
    (tmp_path / "afile.txt").write_text("x")
    missing = str(tmp_path / "no-such-run")            # had it been read first, the error would name it
    assert main([command, missing, "--out", str(tmp_path / "afile.txt" / name)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{tmp_path / 'afile.txt'} is a file, not a directory" in err
    # a read-only directory, as a user who is not root sees it (the tests may run as root)
    (tmp_path / "ro").mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, m, **kw: False if str(p) == str(tmp_path / "ro") else real(p, m, **kw))
    assert main([command, missing, "--out", str(tmp_path / "ro" / name)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"cannot write in {tmp_path / 'ro'}: permission denied" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile.txt", "ro"] and not any((tmp_path / "ro").iterdir())


@pytest.mark.skipif(__import__("os").geteuid() == 0, reason="root may write in a read-only directory")
@pytest.mark.parametrize("command, name", [("animate", "a.gif"), ("report", "r.html")])
def test_read_only_directory(short_runs, tmp_path, capsys, command, name):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert main([command, str(short_runs[0]), "--out", str(ro / name)]) == 2
    finally:
        ro.chmod(0o755)
    assert "permission denied" in capsys.readouterr().err and not any(ro.iterdir())


def test_help_states_the_frame_limit():
    from ddmr.analysis.animate import MAX_FRAMES, SECONDS_PER_FRAME
    from ddmr.cli import build_parser
    text = " ".join(build_parser()._subparsers._group_actions[0].choices["animate"].format_help().split())
    assert f"at most {MAX_FRAMES:,} frames (about {MAX_FRAMES * SECONDS_PER_FRAME / 60:.0f} min to render)" in text
