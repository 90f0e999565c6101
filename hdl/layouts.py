"""Payload layouts shared by the extraction blocks, all derived from CoreParams."""

from amaranth.hdl import unsigned
from amaranth.lib import data, wiring
from amaranth.lib.wiring import Out

__all__ = ["patch_layout", "video_layout", "pixel_tag_layout", "video_status_signature"]


def patch_layout(params):
    """A W x W patch, element t = i*W + j, row i and column j of the patch."""
    return data.ArrayLayout(unsigned(params.pixel_bits), params.patch_bits)


def video_layout(params):
    """One input pixel with its frame markers (docs/spec.md section 9)."""
    return data.StructLayout({
        "pixel": unsigned(params.pixel_bits),
        "sof": unsigned(1),            # first pixel of a frame
        "eol": unsigned(1),            # last pixel of a line
        "eof": unsigned(1),            # last pixel of the frame (implies eol)
    })


def pixel_tag_layout(params):
    """What travels with every item of a frame through the pipeline."""
    return data.StructLayout({
        "row": unsigned(params.row_bits),
        "col": unsigned(params.col_bits),
        "first": unsigned(1),          # output pixel (0, 0)
        "last": unsigned(1),           # last item of the frame (or its error item)
        "border": unsigned(1),         # the patch leaves the frame: PFV = 0
        "error": unsigned(1),          # the frame was malformed and is dropped
    })


def video_status_signature(params):
    """Counters and flags of the video input (separate ports in Verilog)."""
    return wiring.Signature({
        "frames": Out(16),             # well-formed frames finished (wraps)
        "errors": Out(16),             # malformed frames and stray pixel runs (wraps)
        "last_error": Out(3),          # model.video.VideoError of the latest
        "in_frame": Out(1),            # a frame is being taken or flushed
    })
