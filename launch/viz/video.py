"""The MP4 encoder of `swarm render`: H.264 (yuv420p) through imageio-ffmpeg's bundled ffmpeg
(docs/render.md). imageio_ffmpeg is imported where it is used."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from types import TracebackType

import numpy as np

from swarm.errors import UsageError

MAX_SIZE = (3840, 2160)  # px
MIN_SIDE = 16  # px


def check_size(size: tuple[int, int]) -> tuple[int, int]:
    w, h = size
    (mw, mh), text = MAX_SIZE, f"{w}x{h}"
    if not (MIN_SIDE <= w <= mw and MIN_SIDE <= h <= mh):
        raise UsageError(f"--size {text}: each side from {MIN_SIDE} px, at most {mw}x{mh}")
    if w % 2 or h % 2:
        even = f"{w + w % 2}x{h + h % 2}"
        raise UsageError(f"--size {text}: width and height must be even (H.264, yuv420p), e.g. {even}")
    return w, h


class VideoWriter:
    """H.264 MP4 (yuv420p) through imageio-ffmpeg's bundled ffmpeg, one frame at a time (the
    encoder runs in its own process, beside the renderer)."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float, crf: int = 20):
        """Args:
        path: the MP4 to write (its folder must exist).
        size: (width, height) px, each even.
        fps: frames per second of the video.
        crf: x264's constant rate factor (0 lossless … 51; 20 is visually clean).
        """
        import imageio_ffmpeg

        self.path, self.size, self.frames = Path(path), check_size(size), 0
        self._gen = imageio_ffmpeg.write_frames(
            str(self.path),
            self.size,
            fps=fps,
            codec="libx264",
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            quality=None,
            macro_block_size=1,  # sizes are even already: never rescale
            ffmpeg_log_level="error",
            output_params=["-crf", str(crf), "-preset", "veryfast", "-movflags", "+faststart"],
        )
        self._gen.send(None)  # starts ffmpeg

    def write(self, frame: np.ndarray) -> None:
        """One (H, W, 3) uint8 RGB frame."""
        w, h = self.size
        if frame.shape != (h, w, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame of shape {frame.shape} {frame.dtype}, expected ({h}, {w}, 3) uint8")
        self._gen.send(np.ascontiguousarray(frame))
        self.frames += 1

    def close(self) -> None:
        if self._gen is not None:
            self._gen.close()  # waits for ffmpeg to finish the file
            self._gen = None

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def write_mp4(frames: Iterable[np.ndarray], path: Path, fps: float) -> int:
    """Encode `frames` ((H, W, 3) uint8, one size) into `path`; returns how many."""
    it = iter(frames)
    first = next(it, None)
    if first is None:
        raise ValueError("no frames to write")
    with VideoWriter(path, (first.shape[1], first.shape[0]), fps) as v:
        v.write(first)
        for f in it:
            v.write(f)
    return v.frames
