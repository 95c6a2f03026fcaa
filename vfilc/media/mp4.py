"""What an MP4 file holds: its codec, size, frames and duration (:func:`mp4_info`), and the
one-line problem of a file the book cannot play (:func:`video_file_problem`).

The brands, the duration and each track's codec, frame size and frame count are FFmpeg's
reading of the file, through PyAV (``av``).  FFmpeg does not say where the ``moov`` box lies,
so the order of the top-level boxes is read here from their headers alone
(:func:`_top_level_boxes`).  Before FFmpeg opens the file, its first box refuses a file that
is not an MP4 and that scan one that is truncated; FFmpeg's own errors become
:class:`ValueError`, so a file the book cannot play gets a one-line reason, not a traceback.
"""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import av.stream

__all__ = [
    "Mp4Info",
    "mp4_info",
    "video_file_problem",
]


@dataclasses.dataclass(frozen=True)
class Mp4Info:
    """What :func:`mp4_info` read: the ``ftyp`` brands, the movie duration (``mvhd``), each
    track's handler (``vide``, ``soun``, else FFmpeg's stream type), codec tag (the sample
    entry: ``avc1`` is H.264), frame size and sample count, and whether the ``moov`` box
    comes before ``mdat`` (``+faststart``: playback starts before the whole file has
    arrived)."""

    major_brand: str
    brands: tuple[str, ...]
    duration_s: float
    tracks: tuple[dict[str, Any], ...]
    faststart: bool

    @property
    def video_codecs(self) -> tuple[str, ...]:
        return tuple(t["codec"] for t in self.tracks if t["handler"] == "vide")


def _top_level_boxes(path: Path) -> list[bytes]:
    """The types of the file's top-level boxes, in order; raise :class:`ValueError` where a
    box runs past the end of the file (a truncated file)."""
    kinds = []
    with path.open("rb") as f:
        end = f.seek(0, 2)
        pos = 0
        while pos + 8 <= end:
            f.seek(pos)
            head = f.read(16)
            size, kind = struct.unpack(">I4s", head[:8])
            length = 8
            if size == 1:
                if len(head) < 16:
                    raise ValueError("truncated box header")
                size, length = struct.unpack(">Q", head[8:16])[0], 16
            elif size == 0:  # the last box, up to the end of the file
                size = end - pos
            if size < length or pos + size > end:
                name = kind.decode("latin-1")
                raise ValueError(f"box {name!r} at byte {pos} runs past the end of the file")
            kinds.append(kind)
            pos += size
    return kinds


_HANDLERS = {"video": "vide", "audio": "soun"}


def _track(stream: av.stream.Stream) -> dict[str, Any]:
    cc = stream.codec_context
    video = stream.type == "video"
    return {
        "handler": _HANDLERS.get(stream.type, stream.type),
        "codec": cc.codec_tag if cc is not None else "",
        "width": cc.width if video else 0,
        "height": cc.height if video else 0,
        "samples": stream.frames,
    }


def mp4_info(path: Path | str) -> Mp4Info:
    """Read an MP4 file's metadata; raise :class:`ValueError` if it is not one."""
    import av  # here, not at module level: its FFmpeg libraries load in about 0.1-0.25 s

    path = Path(path)
    with path.open("rb") as f:
        if f.read(8)[4:] != b"ftyp":
            raise ValueError(f"{path} is not an MP4 file: it does not start with an ftyp box")
    order = _top_level_boxes(path)
    if b"moov" not in order or b"mdat" not in order:
        raise ValueError(f"{path} has no moov or no mdat box: not a complete movie")
    try:
        with av.open(str(path)) as c:
            meta = dict(c.metadata)
            duration = c.duration / av.time_base if c.duration else 0.0
            tracks = tuple(_track(s) for s in c.streams)
    except av.FFmpegError as err:
        raise ValueError(f"FFmpeg cannot read {path}: {err.strerror}") from None
    compatible = meta.get("compatible_brands", "")
    return Mp4Info(
        meta.get("major_brand", ""),
        tuple(compatible[i : i + 4] for i in range(0, len(compatible) - 3, 4)),
        duration,
        tracks,
        order.index(b"moov") < order.index(b"mdat"),
    )


def video_file_problem(path: Path) -> str:
    """What is wrong with a video file for the book ('' if nothing)."""
    if not path.is_file():
        return "is missing"
    try:
        info = mp4_info(path)
    except (OSError, ValueError) as err:
        return f"is not a readable MP4 ({err})"
    if "avc1" not in info.video_codecs:
        return f"has no H.264 (avc1) video track (video tracks: {list(info.video_codecs)})"
    if not info.duration_s > 0:
        return "has zero duration"
    return ""
