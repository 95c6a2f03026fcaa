"""What an MP4 file holds: its codec, size, frames and duration (:func:`mp4_info`), and the
one-line problem of a file the book cannot play (:func:`video_file_problem`).
"""

from __future__ import annotations

import dataclasses
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = [
    "Mp4Info",
    "mp4_info",
    "video_file_problem",
]


@dataclasses.dataclass(frozen=True)
class Mp4Info:
    """What :func:`mp4_info` read: the ``ftyp`` brands, the movie duration (``mvhd``), each
    track's handler and sample entry (``avc1`` is H.264), frame size and sample count, and
    whether the ``moov`` box comes before ``mdat`` (``+faststart``: playback starts before
    the whole file has arrived)."""

    major_brand: str
    brands: tuple[str, ...]
    duration_s: float
    tracks: tuple[dict[str, Any], ...]
    faststart: bool

    @property
    def video_codecs(self) -> tuple[str, ...]:
        return tuple(t["codec"] for t in self.tracks if t["handler"] == "vide")


_CONTAINERS = {b"moov", b"trak", b"mdia", b"minf", b"stbl"}


def _boxes(buf: bytes, start: int, end: int) -> Iterator[tuple[bytes, int, int]]:
    """(type, payload start, box end) of the boxes in ``buf[start:end]``."""
    pos = start
    while pos + 8 <= end:
        size, kind = struct.unpack(">I4s", buf[pos : pos + 8])
        head = 8
        if size == 1:
            if pos + 16 > end:
                raise ValueError("truncated box header")
            size = struct.unpack(">Q", buf[pos + 8 : pos + 16])[0]
            head = 16
        elif size == 0:
            size = end - pos
        if size < head or pos + size > end:
            raise ValueError(f"box {kind!r} at byte {pos} runs past its container")
        yield kind, pos + head, pos + size
        pos += size


def mp4_info(path: Path | str) -> Mp4Info:
    """Read the boxes of an MP4 file; raise :class:`ValueError` if it is not one."""
    buf = Path(path).read_bytes()
    top = list(_boxes(buf, 0, len(buf)))
    if not top or top[0][0] != b"ftyp":
        raise ValueError(f"{path} is not an MP4 file: it does not start with an ftyp box")
    _, a, b = top[0]
    major = buf[a : a + 4].decode("latin-1")
    brands = tuple(buf[i : i + 4].decode("latin-1") for i in range(a + 8, b - 3, 4))
    order = [k for k, _, _ in top]
    if b"moov" not in order or b"mdat" not in order:
        raise ValueError(f"{path} has no moov or no mdat box: not a complete movie")
    duration = 0.0
    tracks: list[dict[str, Any]] = []

    def walk(start: int, end: int, track: dict[str, Any] | None) -> None:
        nonlocal duration
        for kind, a, b in _boxes(buf, start, end):
            if kind == b"mvhd":
                if buf[a] == 1:
                    scale, dur = struct.unpack(">IQ", buf[a + 20 : a + 32])
                else:
                    scale, dur = struct.unpack(">II", buf[a + 12 : a + 20])
                duration = dur / scale if scale else 0.0
            elif kind == b"trak":
                t: dict[str, Any] = {"handler": "", "codec": "", "width": 0, "height": 0}
                t["samples"] = 0
                walk(a, b, t)
                tracks.append(t)
            elif kind in _CONTAINERS:
                walk(a, b, track)
            elif track is not None and kind == b"hdlr":
                track["handler"] = buf[a + 8 : a + 12].decode("latin-1")
            elif track is not None and kind == b"stsd":
                entries = list(_boxes(buf, a + 8, b))
                if entries:
                    codec, ea, _ = entries[0]
                    track["codec"] = codec.decode("latin-1")
                    if track["handler"] == "vide":
                        track["width"], track["height"] = struct.unpack(
                            ">HH", buf[ea + 24 : ea + 28]
                        )
            elif track is not None and kind == b"stts":
                (count,) = struct.unpack(">I", buf[a + 4 : a + 8])
                track["samples"] = sum(
                    struct.unpack(">I", buf[a + 8 + 8 * i : a + 12 + 8 * i])[0]
                    for i in range(count)
                )

    moov = next((a, b) for k, a, b in top if k == b"moov")
    walk(*moov, None)
    return Mp4Info(
        major, brands, duration, tuple(tracks), order.index(b"moov") < order.index(b"mdat")
    )


def video_file_problem(path: Path) -> str:
    """What is wrong with a video file for the book ('' if nothing)."""
    if not path.is_file():
        return "is missing"
    try:
        info = mp4_info(path)
    except (OSError, ValueError, struct.error) as err:
        return f"is not a readable MP4 ({err})"
    if "avc1" not in info.video_codecs:
        return f"has no H.264 (avc1) video track (video tracks: {list(info.video_codecs)})"
    if not info.duration_s > 0:
        return "has zero duration"
    return ""
