"""Avalon-ST Video packets and what the video input makes of them.

The protocol (Intel, "Video and Image Processing Suite User Guide", UG 683416,
section 2.2 "Avalon-ST Video Packets" and 2.2.1 "Avalon-ST Video Control
Packets"): a packet's first beat (startofpacket) carries the packet type in
the low nibble of its symbol, 0 = video data, 15 = control, 1..8 = user,
other values reserved; the beats after a control packet's type carry nine
nibbles in the low 4 bits of each symbol, D0..D3 = width[15:12]..[3:0],
D4..D7 = height[15:12]..[3:0], D8 = interlacing[3:0]; further beats are
ignored. Here one symbol (one colour plane, `pixel_bits`) travels per beat.

`sink_events` is the bit-exact model of `hdl.video_input.VideoInput`: a video
packet becomes the pixel stream of model.video, eol every X pixels (X from the
last complete control packet, or the register when none came or `force`), eof
on endofpacket. A packet that ends inside a line therefore ends in a SHORT_LINE
for TakePatch; one that ends at a line boundary is a frame of the rows it has,
and is counted as a mismatch whenever its length is not X x H. A video packet
cut by a new startofpacket has no eof: TakePatch flags EARLY_SOF at the next
frame.
"""

from dataclasses import dataclass

import numpy as np

from ..spec import CONTROL, PROGRESSIVE, VIDEO

__all__ = ["VIDEO", "CONTROL", "PROGRESSIVE", "Beat", "control_packet", "video_packet",
           "user_packet", "sink_events", "SinkCounters"]

_MASK16 = 0xFFFF


@dataclass(frozen=True)
class Beat:
    data: int
    sop: bool = False
    eop: bool = False


def _packet(kind, payload):
    beats = [Beat(kind, sop=True, eop=not payload)]
    beats += [Beat(int(d), eop=n == len(payload) - 1) for n, d in enumerate(payload)]
    return beats


def control_packet(width, height, interlace=PROGRESSIVE, *, upper=0):
    """A control packet; `upper` fills the symbol bits above each nibble (ignored)."""
    nibbles = [(width >> s) & 15 for s in (12, 8, 4, 0)]
    nibbles += [(height >> s) & 15 for s in (12, 8, 4, 0)] + [interlace & 15]
    return _packet(CONTROL | upper << 4, [n | upper << 4 for n in nibbles])


def video_packet(frame):
    """A video packet of a 2-D array of pixels, raster order."""
    return _packet(VIDEO, np.asarray(frame).ravel().tolist())


def user_packet(kind, payload):
    return _packet(kind, payload)


@dataclass
class SinkCounters:
    width: int = 0              # announced by the last complete control packet
    height: int = 0
    interlace: int = 0
    control: bool = False       # a complete control packet has come
    mismatches: int = 0         # video packets whose length is not X x H (wraps at 16 bits)
    skipped: int = 0            # packets of other types (wraps at 16 bits)


def sink_events(beats, params, *, register=(0, 0), force=False):
    """The (pixel, sof, eol, eof) stream and the SinkCounters of accepted beats."""
    c = SinkCounters()
    events, state = [], "idle"
    nibbles, x, y, width, height, first = [], 0, 0, 0, 0, False
    for beat in beats:
        kind = beat.data & 15
        if beat.sop:
            if state == "video":
                c.mismatches += 1                       # cut short by a new packet
            state = "idle" if beat.eop else {VIDEO: "video", CONTROL: "control"}.get(kind, "skip")
            if kind == VIDEO:
                c.mismatches += beat.eop                # a video packet without pixels
                use_control = c.control and not force
                width = c.width if use_control else register[0]
                height = c.height if use_control else register[1]
                x, y, first = 0, 0, True
            elif kind == CONTROL:
                nibbles = []
            else:
                c.skipped += 1
            continue
        if state == "control":
            nibbles = (nibbles + [kind])[:9]
            if beat.eop:
                state = "idle"
                if len(nibbles) == 9:
                    value = int("".join(f"{n:x}" for n in nibbles), 16)
                    c.width, c.height, c.interlace = value >> 20, (value >> 4) & _MASK16, value & 15
                    c.control = True
        elif state == "video":
            line_end = x == (width - 1) & _MASK16
            frame_end = line_end and y == (height - 1) & _MASK16
            events.append((beat.data, first, line_end, beat.eop))
            first = False
            if beat.eop:
                c.mismatches += not frame_end
                state = "idle"
            x, y = (0, (y + 1) & _MASK16) if line_end else ((x + 1) & _MASK16, y)
        elif state == "skip" and beat.eop:
            state = "idle"
    c.mismatches &= _MASK16
    c.skipped &= _MASK16
    return events, c
