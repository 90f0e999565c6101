"""The video input: a pixel stream with frame markers, and what the core makes
of it, well-formed or not (docs/spec.md section 9).

A stream is a sequence of (pixel, sof, eol, eof): sof on the first pixel of a
frame, eol on the last pixel of each line, eof on the last pixel of the frame
(eof implies eol). The frame size comes from the stream: the width from the
first line, the height from eof. Each frame becomes a sequence of items, one
per pixel in raster order (row, col, border flag, the pixel's patch or zeros on
the border), the first marked `first` and the last `last`. A malformed frame
ends in a single item with `error` and `last` set; the stream is then dropped
up to the next sof, and the next frame is served normally.
"""

from dataclasses import dataclass

import numpy as np

from ..spec import VideoError

__all__ = ["VideoError", "Item", "frame_events", "take_patch_items"]


@dataclass(frozen=True)
class Item:
    row: int
    col: int
    first: bool
    last: bool
    border: bool
    error: bool
    patch: tuple          # T pixels, t = i*W + j; zeros on the border and on errors


def frame_events(frame):
    """The well-formed stream of one frame: a list of (pixel, sof, eol, eof)."""
    frame = np.asarray(frame)
    h, w = frame.shape
    return [(int(frame[r, c]), r == 0 and c == 0, c == w - 1, r == h - 1 and c == w - 1)
            for r in range(h) for c in range(w)]


def take_patch_items(events, params):
    """The items of a stream, and the counters: (items, frames, errors, last_error)."""
    w = params.patch_size
    lag = params.patch_lag
    zero = (0,) * params.patch_bits
    items, frames, errors, last_error = [], 0, 0, VideoError.NONE
    state, i = "idle", 0
    while i < len(events):
        pixel, sof, eol, eof = events[i]
        eol = eol or eof
        if state in ("idle", "discard"):
            if not sof:
                if state == "idle":
                    errors, last_error, state = errors + 1, VideoError.NO_SOF, "discard"
                i += 1
                continue
            state, x, y, width, rows, out = "frame", 0, 0, None, [[]], 0
        elif sof:
            fault = VideoError.EARLY_SOF
            items.append(Item(0, 0, False, True, True, True, zero))
            errors, last_error, state = errors + 1, fault, "idle"
            continue                                   # the sof pixel starts the next frame
        fault = VideoError.NONE
        if x >= params.max_width or y >= params.max_height:
            fault = VideoError.TOO_LARGE
        elif (width is None and (eof or (eol and x + 1 < w))) or (eof and y + 1 < w):
            fault = VideoError.TOO_SMALL
        elif width is not None and eol != (x == width - 1):
            fault = VideoError.SHORT_LINE if eol else VideoError.LONG_LINE
        i += 1
        if fault:
            items.append(Item(0, 0, False, True, True, True, zero))
            errors, last_error, state = errors + 1, fault, "discard"
            continue
        rows[-1].append(pixel)
        if (y, x) >= (lag, lag):                       # emit output pixel n - lag*(X+1)
            border = not (y >= w - 1 and x >= w - 1)
            patch = zero if border else tuple(
                rows[y - w + 1 + r][x - w + 1 + c] for r in range(w) for c in range(w))
            row, col = divmod(out, width)
            items.append(Item(row, col, out == 0, False, border, False, patch))
            out += 1
        if eol:
            width = x + 1 if width is None else width
            x, y = 0, y + 1
            rows.append([])
        else:
            x += 1
        if eof:
            total = y * width
            while out < total:                          # the bottom border
                row, col = divmod(out, width)
                items.append(Item(row, col, False, out == total - 1, True, False, zero))
                out += 1
            frames, state = frames + 1, "idle"
    return items, frames, errors, last_error

