"""MP4 output of a run's frames: the H.264 writer (imageio-ffmpeg) and the caption drawn on a frame.

:class:`VideoWriter` encodes (H, W, 3) uint8 frames; :func:`label` puts a caption in a dark box at
a frame's top-left corner. The frames themselves come from :class:`sim.render.OffscreenRenderer`.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from models.errors import RunError

if TYPE_CHECKING:
    from imageio.core.format import Format


@functools.lru_cache(maxsize=1)
def _label_font() -> Any:
    """PIL's bitmap font: a few times cheaper per caption than its default FreeType font."""
    from PIL import ImageFont

    loader = getattr(ImageFont, "load_default_imagefont", None)
    return loader() if loader is not None else ImageFont.load_default()


def label(image: np.ndarray, text: str) -> np.ndarray:
    """Return ``image`` with ``text`` in a dark box at its top-left corner (PIL's built-in font).

    Only the strip under the box is handed to PIL, so a label costs little next to a frame.
    """
    if not text:
        return image
    return label_into(image.copy(), text)


def label_into(image: np.ndarray, text: str) -> np.ndarray:
    """Draw the label of :func:`label` into ``image`` itself (a frame buffer of ours); return it."""
    if not text:
        return image
    from PIL import Image, ImageDraw

    strip_h = min(image.shape[0], 28)
    im = Image.fromarray(np.ascontiguousarray(image[:strip_h]))
    draw = ImageDraw.Draw(im)
    font = _label_font()
    box = draw.textbbox((8, 6), text, font=font)
    draw.rectangle((box[0] - 4, box[1] - 3, box[2] + 4, box[3] + 3), fill=(0, 0, 0))
    draw.text((8, 6), text, fill=(255, 255, 255), font=font)
    image[:strip_h] = np.asarray(im)
    return image


class VideoWriter:
    """H.264 MP4 (libx264, yuv420p: plays in browsers and stock players) via imageio-ffmpeg.

    ``quality`` 1..10 (imageio's scale; 6 = x264 CRF 20), ``preset`` x264's speed preset.
    """

    def __init__(self, path: str | Path, fps: float, *, quality: int = 6, preset: str = "ultrafast") -> None:
        import imageio.v2 as imageio

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = float(fps)
        self.frames = 0
        try:
            self._writer: Format.Writer | None = imageio.get_writer(
                self.path,
                format="FFMPEG",
                mode="I",
                fps=self.fps,
                codec="libx264",
                pixelformat="yuv420p",
                quality=quality,
                macro_block_size=16,
                ffmpeg_log_level="error",
                # x264's ultrafast preset: a fraction of the encoder CPU of the default (medium) for
                # a larger file (about 3x) at the same quality (docs/run.md, "Speed")
                output_params=["-preset", preset],
            )
        except Exception as exc:  # imageio raises plain RuntimeError/OSError when ffmpeg is missing
            raise RunError(f"{self.path}: cannot start the MP4 writer ({exc})") from None

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def append(self, frame: np.ndarray) -> None:
        """Add one (H, W, 3) uint8 frame; every frame must have the same size."""
        if self._writer is None:
            raise RunError(f"{self.path}: a frame appended after close()")
        self._writer.append_data(np.ascontiguousarray(frame))
        self.frames += 1

    def close(self) -> None:
        """Finish the file (writes the moov atom: an unclosed MP4 does not play)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
