"""One trial of an ``evaluate --gif`` animation as a PNG strip: ``python reports/stigmergy/strip.py GIF OUT [TRIAL]``.

The GIF (``sb3-pcdqn evaluate ZIP --gif GIF``, drawn by ``sb3_pcdqn/envs/render.py``) holds up to three
trials; a trial's last frame is the one shown longer. TRIAL (default 0) picks which; its frames are laid
side by side, at most 8 of them, evenly spaced and always with the first and the last, each labelled by
its frame number (the GIF's own caption, with the step, stays above each frame), four to a row.
"""

from __future__ import annotations

import sys

import numpy as np
from PIL import Image, ImageDraw, ImageSequence

MAX_FRAMES = 8
PER_ROW = 4
GAP = 6  # pixels between frames


def trials(gif: Image.Image) -> list[list[Image.Image]]:
    """The GIF's frames, grouped by trial (a trial ends on the frame with the longest duration)."""
    frames = [(frame.convert("RGB"), frame.info.get("duration", 0)) for frame in ImageSequence.Iterator(gif)]
    longest = max(duration for _, duration in frames)
    groups: list[list[Image.Image]] = [[]]
    for image, duration in frames:
        groups[-1].append(image)
        if duration == longest:
            groups.append([])
    return [group for group in groups if group]


def strip(frames: list[Image.Image]) -> Image.Image:
    """Up to :data:`MAX_FRAMES` of ``frames`` (first and last included), side by side, each labelled."""
    picks = sorted({int(round(i)) for i in np.linspace(0, len(frames) - 1, min(MAX_FRAMES, len(frames)))})
    width, height = frames[0].size
    label = 14
    cols = min(PER_ROW, len(picks))
    rows = -(-len(picks) // cols)
    out = Image.new("RGB", (cols * (width + GAP) - GAP, rows * (height + label + GAP) - GAP), (255, 255, 255))
    pen = ImageDraw.Draw(out)
    for slot, index in enumerate(picks):
        left, top = (slot % cols) * (width + GAP), (slot // cols) * (height + label + GAP)
        out.paste(frames[index], (left, top + label))
        pen.text((left + 2, top + 1), f"frame {index} of {len(frames) - 1}", fill=(0, 0, 0))
    return out


def main(argv: list[str]) -> None:
    gif_path, out_path = argv[0], argv[1]
    trial = int(argv[2]) if len(argv) > 2 else 0
    with Image.open(gif_path) as gif:
        groups = trials(gif)
    strip(groups[trial]).save(out_path)
    print(f"wrote {out_path}: trial {trial} of {len(groups)}, {len(groups[trial])} frames")


if __name__ == "__main__":
    main(sys.argv[1:])
