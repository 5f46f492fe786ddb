"""``ddmr animate``: the robots driving their runs, as a GIF (Pillow) or an MP4 (imageio-ffmpeg).

Each frame shows, in a view that follows the robots, every run's robot drawn to scale
from its scenario (chassis, both wheels on the axle, heading arrow), its reference point
(joined to the robot by a thin line: the tracking error), the reference path and the
trail driven so far; several runs are overlaid in the report's colours with a legend; a
clock; and a payload box on the chassis from the moment it lands. An overview of the whole
path shows where the view is.

Frame ``k`` (``k = 0 … ⌊T·fps/speed⌋``, ``T`` the longest run's duration) shows simulated
time ``t_k = k·speed/fps`` [s] and plays at video time ``k/fps``; so a clip holds
``⌊T·fps/speed⌋ + 1`` frames. Each robot is drawn at the logged sample nearest ``t_k``
(at most half a control period away); a run that ended earlier stays where it stopped. A
diverged run is drawn up to its last sample before the divergence, and marked from then on
(a cross on the robot, "LABEL diverged at t = … s" on the frame and in the legend).

A clip is at most :data:`MAX_FRAMES` frames (about 50 ms each to render here, so some 17
minutes at the limit); the GIF is written frame by frame, so memory holds two frames
whatever the length. GIF frame delays are whole hundredths of a second, so an fps that does not divide
100 plays slightly off (20, 25 and 50 are exact).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from .animate_frames import (DIVERGED_COLOR, DPI, MAX_FRAMES, SECONDS_PER_FRAME, SIZE_PX,  # noqa: F401  (re-exported)
                             Animation, check_frames, frame_count, frame_times, robot_outline)

VIDEO_FORMATS = (".gif", ".mp4")


def _write_gif(anim: Animation, path: Path, tick) -> None:
    """Write the GIF frame by frame: memory holds two frames, whatever the clip's length.

    (Pillow's ``save(save_all=True, append_images=...)`` keeps every frame until the end.)
    Each frame after the first is stored as the rectangle that changed (not disposed), so
    the file matches what Pillow writes, less its per-frame colour tables.
    """
    from PIL import GifImagePlugin, Image
    # one palette for the whole clip (from the last frame, where everything is visible, and the
    # first), so that colours do not flicker from frame to frame
    probe = np.concatenate([anim.frame(float(anim.times[-1])), anim.frame(float(anim.times[0]))])
    palette = Image.fromarray(probe).quantize(colors=255, method=Image.Quantize.MEDIANCUT)
    table = bytes(palette.getpalette("RGB")[: 3 * 256]).ljust(3 * 256, b"\0")
    w, h = anim.size_px
    ms = 1000.0 / anim.fps
    with open(path, "wb") as fh:
        fh.write(b"GIF89a" + struct.pack("<HHBBB", w, h, 0x80 | 7, 0, 0) + table
                 + b"!\xff\x0bNETSCAPE2.0\x03\x01" + struct.pack("<H", 0) + b"\0")   # loop forever
        prev = None
        for rgb in anim.frames():
            im = Image.fromarray(rgb).quantize(palette=palette, dither=Image.Dither.NONE)
            idx = np.asarray(im)
            if prev is None:
                box = (0, 0, w, h)
            else:
                changed = idx != prev
                rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
                box = (int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1) if rows.size \
                    else (0, 0, 1, 1)           # the same picture: a one-pixel frame keeps its time
            part = im if box == (0, 0, w, h) else im.crop(box)
            fh.write(b"".join(GifImagePlugin.getdata(part, offset=box[:2], duration=ms, disposal=1)))
            prev = idx
            tick(1)
        fh.write(b";")


def _write_mp4(anim: Animation, path: Path, tick) -> None:
    import imageio_ffmpeg
    writer = imageio_ffmpeg.write_frames(
        str(path), anim.size_px, fps=anim.fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
        quality=8, macro_block_size=2, ffmpeg_log_level="error",
        output_params=["-f", "mp4", "-movflags", "+faststart"])
    writer.send(None)
    try:
        for rgb in anim.frames():
            writer.send(np.ascontiguousarray(rgb))
            tick(1)
    finally:
        writer.close()


def write_animation(anim: Animation, out: Path | str, *, progress=None, force: bool = True) -> Path:
    """Render ``anim`` to ``out`` (``.gif`` or ``.mp4``) atomically; ``progress(n)`` is called
    after each ``n`` frames. An MP4 needs imageio-ffmpeg (``pip install 'ddmr[video]'``).
    An existing ``out`` is replaced only with ``force``."""
    from .outputs import output_file
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in VIDEO_FORMATS:
        raise ValueError(f"`out` must end in .gif or .mp4, got {str(out)!r}.")
    if suffix == ".mp4":
        import imageio_ffmpeg  # noqa: F401  (fail before any work)
    tick = progress or (lambda n: None)
    with output_file(out, force=force) as target:
        (_write_gif if suffix == ".gif" else _write_mp4)(anim, target.tmp, tick)
    return out
