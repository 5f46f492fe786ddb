"""``ddmr report`` and ``ddmr animate``: an HTML page and a video of results directories."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from .common import UserError


def _load_results(dirs):
    from ..analysis.results import ResultsError, load_results
    try:
        return load_results(dirs)
    except ResultsError as exc:
        raise UserError(str(exc)) from None


def cmd_report(args) -> int:
    from ..analysis.outputs import check_output_file
    from ..analysis.report import write_report
    out = Path(args.out)
    if out.suffix.lower() not in (".html", ".htm"):
        raise UserError(f"--out must end in .html, got {str(out)!r}")
    check_output_file(out, force=args.force)
    results = _load_results(args.dirs)
    start = time.perf_counter()
    existed = out.exists()
    write_report(results, out, title=args.title, force=args.force)
    print(f"{'replaced' if existed else 'wrote'} {out} ({len(results.runs)} runs, {out.stat().st_size / 1e6:.1f} MB, "
          f"{time.perf_counter() - start:.1f} s); open it in a browser, no network needed")
    return 0


def cmd_animate(args) -> int:
    from ..analysis.animate import VIDEO_FORMATS, Animation, write_animation
    from ..analysis.outputs import check_output_file
    out = Path(args.out)
    if out.suffix.lower() not in VIDEO_FORMATS:
        raise UserError(f"--out must end in .gif or .mp4, got {str(out)!r}")
    check_output_file(out, force=args.force)
    if args.fps <= 0:
        raise UserError(f"--fps must be an integer > 0, got {args.fps}")
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise UserError(f"--speed must be finite and > 0, got {args.speed!r}")
    if out.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise UserError("--out .mp4 needs imageio-ffmpeg: pip install 'ddmr[video]' (or write a .gif)") from None
    results = _load_results(args.dirs)
    from ..analysis.animate import check_frames
    try:
        check_frames(max(r.t_end_s for r in results.runs), args.fps, args.speed)
    except ValueError as exc:
        raise UserError(f"--fps {args.fps} --speed {args.speed:g}: {exc}") from None
    anim = Animation(results.runs, fps=args.fps, speed=args.speed, title=args.title)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn
    start = time.perf_counter()
    with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                  TimeRemainingColumn(), disable=not sys.stdout.isatty()) as bar:
        task = bar.add_task(f"rendering {out.name}", total=len(anim))
        existed = out.exists()
        write_animation(anim, out, progress=lambda n: bar.update(task, advance=n), force=args.force)
    print(f"{'replaced' if existed else 'wrote'} {out} ({len(anim)} frames, {anim.size_px[0]}x{anim.size_px[1]} px, {args.fps} fps, "
          f"speed x{args.speed:g}, {out.stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - start:.1f} s")
    return 0

