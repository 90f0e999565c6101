"""Patches of a frame as binary codes (docs/spec.md sections 1-2).

The code of the patch whose top-left pixel is (y, x) has bit t = i*W + j set
when T * p[y+i, x+j] >= S, S being the sum of the patch's T = W*W pixels: the
pixel is not below the patch mean, compared exactly and without a divider.
"""

import numpy as np

__all__ = ["check_frame", "code_dtype", "patch_codes", "binarize_patches", "frame_patches"]


def check_frame(frame, params):
    """The frame as a 2-D integer array; raises TypeError/ValueError on bad input."""
    frame = np.asarray(frame)
    if frame.dtype == bool or not np.issubdtype(frame.dtype, np.integer):
        raise TypeError(f"a frame must hold integer pixels, not {frame.dtype}: "
                        f"convert to integers 0..{params.pixel_max} first")
    if frame.ndim != 2:
        raise ValueError(f"a frame must be 2-D (height, width), not of shape {frame.shape}")
    w = params.patch_size
    if frame.shape[0] < w or frame.shape[1] < w:
        raise ValueError(f"frame of shape {frame.shape} is smaller than a {w}x{w} patch")
    if frame.size and (frame.min() < 0 or frame.max() > params.pixel_max):
        raise ValueError(f"pixel values {frame.min()}..{frame.max()} are out of range: "
                         f"allowed 0..{params.pixel_max} ({params.pixel_bits}-bit pixels)")
    return frame


def code_dtype(params):
    """The narrowest unsigned dtype that holds a T-bit code."""
    for dtype in (np.uint8, np.uint16, np.uint32, np.uint64):
        if np.iinfo(dtype).bits >= params.patch_bits:
            return np.dtype(dtype)


def _work_dtype(params):
    return np.int16 if params.patch_bits * params.pixel_max <= np.iinfo(np.int16).max else np.int32


def patch_codes(frame, params):
    """Codes of every whole patch: shape (H-W+1, X-W+1), bit t = i*W + j."""
    frame = check_frame(frame, params)
    w, t_bits = params.patch_size, params.patch_bits
    img = frame.astype(_work_dtype(params))
    h_out, w_out = img.shape[0] - w + 1, img.shape[1] - w + 1
    row_sums = img[:, :w_out].copy()
    for j in range(1, w):
        row_sums += img[:, j:j + w_out]
    sums = row_sums[:h_out].copy()
    for i in range(1, w):
        sums += row_sums[i:i + h_out]
    scaled = img * img.dtype.type(t_bits)
    dtype = code_dtype(params)
    codes = np.zeros((h_out, w_out), dtype)
    bit = np.empty((h_out, w_out), bool)
    shifted = np.empty((h_out, w_out), dtype)
    for t in range(t_bits):
        i, j = divmod(t, w)
        np.greater_equal(scaled[i:i + h_out, j:j + w_out], sums, out=bit)
        np.left_shift(bit, t, out=shifted, dtype=dtype, casting="unsafe")
        codes |= shifted
    return codes


def binarize_patches(patches, params):
    """Codes of a batch of patches given as (N, T) pixels, pixel t = i*W + j."""
    patches = np.asarray(patches)
    if patches.ndim != 2 or patches.shape[1] != params.patch_bits:
        raise ValueError(f"patches must be (N, {params.patch_bits}), not {patches.shape}")
    p = patches.astype(np.int64)
    bits = p * params.patch_bits >= p.sum(axis=1, keepdims=True)
    weights = np.uint64(1) << np.arange(params.patch_bits, dtype=np.uint64)
    return (bits.astype(np.uint64) * weights).sum(axis=1, dtype=np.uint64)


def frame_patches(frame, params):
    """Every whole patch of a frame in raster order of its top-left pixel: (N, T)."""
    frame = check_frame(frame, params)
    w = params.patch_size
    windows = np.lib.stride_tricks.sliding_window_view(frame, (w, w))
    return windows.reshape(-1, w * w)
