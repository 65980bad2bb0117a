"""The pictures of a LeRobotDataset v3.0: mp4 videos (dtype "video"), or, for a dataset recorded without videos
(LeRobot's `use_videos=False`), images in the data parquet files (dtype "image").

An image feature's column holds, per frame, Hugging Face datasets' Image struct {bytes, path}: LeRobot embeds the
image file's bytes (PNG, TIFF for depth maps) before it writes the parquet file, so `bytes` is the whole file and
`path` only its name. A video is read forward with imageio-ffmpeg's ffmpeg (h264, hevc or LeRobot's default AV1).
"""

from __future__ import annotations

import io
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image

from vkt_data.importers.common import SourceFormatError, field, require_file, tool_message

log = logging.getLogger(__name__)
PICTURE_TYPES = ("video", "image")  # the dtypes of info.json features that hold pictures
OPEN_TRIES = 2  # a video that ffmpeg fails to open is tried once more


def parquet_images(column: np.ndarray, path: Path, key: str) -> np.ndarray:
    """(S, H, W, 3) uint8 from an image column's structs {bytes, path} (one per frame, all of one size)."""
    pictures = []
    for frame, cell in enumerate(column):
        data = cell.get("bytes") if isinstance(cell, dict) else None
        if not data:
            raise SourceFormatError(
                f"{path}: {key} of frame {frame} holds no image bytes (got {tool_message(repr(cell), 80)}); "
                "LeRobot embeds them"
            )
        try:
            with Image.open(io.BytesIO(data)) as image:
                pictures.append(np.asarray(image.convert("RGB"), dtype=np.uint8))
        except OSError as err:
            raise SourceFormatError(f"{path}: {key} of frame {frame} is not an image ({tool_message(err)})") from err
    if len({p.shape for p in pictures}) > 1:
        raise SourceFormatError(f"{path}: {key} holds images of sizes {sorted({p.shape for p in pictures})}")
    return np.stack(pictures)


class Videos:
    """One forward reader per video key; a key's reader moves on when its episodes reach another file."""

    def __init__(self, root: Path, template: str | None, info_path: Path):
        self.root, self.template, self.info_path = root, template, info_path
        self._readers: dict[str, VideoFrames] = {}

    def frames(self, key: str, meta: dict, indices: np.ndarray) -> np.ndarray:
        if not self.template:
            raise SourceFormatError(f"{self.info_path}: no video_path template, but video features were asked for")
        chunk = int(field(meta, f"videos/{key}/chunk_index", "meta/episodes"))
        file = int(field(meta, f"videos/{key}/file_index", "meta/episodes"))
        path = self.root / self.template.format(video_key=key, chunk_index=chunk, file_index=file)
        reader = self._readers.get(key)
        if reader is None or reader.path != path:
            if reader is not None:
                reader.close()
            reader = self._readers[key] = VideoFrames(require_file(path, f"LeRobot video for {key!r}"))
        return reader.frames(indices)


class VideoFrames:
    """Frames of one mp4 decoded forward once; reopened only when an earlier frame is asked for.

    imageio-ffmpeg learns the stream's size by parsing ffmpeg's stderr, where ffmpeg's interactive prompt (it reads
    keys from stdin) can split the line it parses: `-nostdin` stops the prompt (the frames are the same). An open
    that fails all the same (once, under load) is tried again once."""

    def __init__(self, path: Path):
        self.path = path
        self._reader = None
        self._next = 0  # index of the next frame the decoder yields
        self._last: np.ndarray | None = None

    def _open(self) -> None:
        import imageio_ffmpeg

        self.close()
        for attempt in range(1, OPEN_TRIES + 1):
            reader = imageio_ffmpeg.read_frames(str(self.path), pix_fmt="rgb24", input_params=["-nostdin"])
            try:
                self.width, self.height = next(reader)["size"]
                break
            except (OSError, RuntimeError) as err:
                reader.close()
                message = f"{self.path}: ffmpeg cannot open it ({tool_message(err)})"
                if attempt == OPEN_TRIES:
                    raise SourceFormatError(f"{message}, {OPEN_TRIES} times") from err
                log.warning("%s; trying again", message)
        self._reader = reader
        self._next, self._last = 0, None

    def frames(self, indices: Sequence[int]) -> np.ndarray:
        indices = np.asarray(indices, dtype=np.int64)
        if indices.min() < 0:
            raise SourceFormatError(f"{self.path}: frame {indices.min()} was asked for (a negative timestamp)")
        order = np.argsort(indices, kind="stable")
        if self._reader is None or indices[order[0]] < self._next - 1:
            self._open()
        out = np.empty((len(indices), self.height, self.width, 3), dtype=np.uint8)
        for k in order:
            while self._next <= indices[k]:
                try:
                    raw = next(self._reader)
                except StopIteration:
                    raise SourceFormatError(
                        f"{self.path}: has {self._next} frames, but frame {indices[k]} was asked for"
                    ) from None
                except RuntimeError as err:
                    raise SourceFormatError(f"{self.path}: ffmpeg stopped ({tool_message(err)})") from err
                self._last = np.frombuffer(raw, dtype=np.uint8).reshape(self.height, self.width, 3)
                self._next += 1
            out[k] = self._last
        return out

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None
