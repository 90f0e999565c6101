"""Float variants of the network, for the comparisons of the paper's Fig. 5.

Each variant encodes a batch of greyscale images (N, h, w) into one feature
vector of 4K per image, pooled over the quadrants of the whole image as
model.pool does: rows split at h//2, columns at w//2, quadrants top-left,
top-right, bottom-left, bottom-right, feature q*K + k. Only pixels whose whole
W x W patch fits in the image contribute; the patch of pixel (r, c) starts at
row r-A, column c-A (A = (W-1)//2, params.patch_anchor), as in model.extract.

    real     Coates, Lee & Ng 2011. A patch (pixel t = i*W + j, 0..255) is
             normalized, x = (p - mean(p)) / sqrt(var(p) + 10) (var over T-1,
             as Coates' code), and whitened, y = (x - m) @ Z (ZCA, eps 0.1);
             z_k = |y - c_k| to the k-means centres c_k and
             f_k = max(0, mean_k'(z) - z_k). Sums -> float32.
    binary1  binary patch codes (model.binarize) and binary fields D_k,
             DV_k = popcount(b ^ D_k), f_k = max(0, mean_k'(DV) - DV_k), real
             valued. Sums -> float32.
    binary2  the hardware: the PFV bits of model.extract, counted and
             saturated at fv_max -> int64, = model.pool.pool_features over the
             rectangle (0, 0, h-1, w-1) (without its max_quadrant check).
"""

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from threadpoolctl import threadpool_limits

from .binarize import patch_codes
from .dictionary import Dictionary
from .extract import ActivationTable, distances, pfv_of_codes, unpack_pfv

__all__ = ["RealFields", "learn_real_fields", "encode_real", "encode_binary1",
           "encode_binary2"]

_CHUNK = 1 << 20           # elements of the largest (patches x K) temporary
_NORM_EPS = 10.0           # added to the patch variance (0..255 pixel units)
_ZCA_EPS = 0.1             # added to the eigenvalues of the whitening


# -- shared ---------------------------------------------------------------------
def _check_images(images, patch_size, pixel_max):
    """The batch as an (N, h, w) integer array; raises TypeError/ValueError."""
    images = np.asarray(images)
    if images.dtype == bool or not np.issubdtype(images.dtype, np.integer):
        raise TypeError(f"images must hold integer pixels, not {images.dtype}: "
                        f"convert to integers 0..{pixel_max} (e.g. uint8) first")
    if images.ndim != 3:
        raise ValueError(f"images must be a 3-D batch (N, height, width), not of "
                         f"shape {images.shape}")
    if images.shape[1] < patch_size or images.shape[2] < patch_size:
        raise ValueError(f"images of {images.shape[1]}x{images.shape[2]} are smaller "
                         f"than a {patch_size}x{patch_size} patch")
    if images.size and (images.min() < 0 or images.max() > pixel_max):
        raise ValueError(f"pixel values {images.min()}..{images.max()} are out of "
                         f"range: allowed 0..{pixel_max}")
    return images


def _pool(maps, image_shape, patch_size, dtype):
    """(n, h-W+1, w-W+1, K) responses of the whole patches -> (n, 4K) quadrant sums."""
    # Patch (y, x) belongs to pixel (y+A, x+A): top when y+A < h//2, left likewise.
    a = (patch_size - 1) // 2
    ys, xs = image_shape[0] // 2 - a, image_shape[1] // 2 - a
    quads = (maps[:, :ys, :xs], maps[:, :ys, xs:], maps[:, ys:, :xs], maps[:, ys:, xs:])
    return np.concatenate([q.sum(axis=(1, 2), dtype=dtype) for q in quads], axis=1)


def _chunks(num_images, patches_per_image, num_fields):
    """Slices of the batch whose (patches x K) temporaries hold about _CHUNK elements."""
    step = max(1, _CHUNK // max(1, patches_per_image * num_fields))
    return (slice(s, s + step) for s in range(0, num_images, step))


# -- real: Coates, Lee & Ng 2011 ---------------------------------------------------
@dataclass(frozen=True)
class RealFields:
    """K real-valued W x W receptive fields and the whitening they live in.

    centres (K, T) are k-means centres of normalized, whitened patches (pixel
    t = i*W + j); a normalized patch x is whitened as (x - mean) @ whitening.
    """

    centres: np.ndarray
    mean: np.ndarray
    whitening: np.ndarray
    patch_size: int

    def __post_init__(self):
        w = self.patch_size
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or w < 2:
            raise ValueError(f"patch_size = {w!r} is out of range: allowed 2 or more")
        t = int(w) * int(w)
        centres, mean, zca = (np.asarray(a, np.float64)
                              for a in (self.centres, self.mean, self.whitening))
        if centres.ndim != 2 or centres.shape[1] != t or not centres.shape[0]:
            raise ValueError(f"centres must be (K, {t}), not {centres.shape}")
        if mean.shape != (t,) or zca.shape != (t, t):
            raise ValueError(f"mean and whitening must be ({t},) and ({t}, {t}), "
                             f"not {mean.shape} and {zca.shape}")
        for name, value in (("centres", centres), ("mean", mean), ("whitening", zca)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "patch_size", int(w))

    @property
    def num_fields(self):
        return self.centres.shape[0]


def _normalize(patches):
    """Brightness/contrast normalization of (P, T) float patches, in place.

    The variance is the unbiased one (T - 1), as MATLAB's var in Coates' code.
    """
    patches -= patches.mean(axis=1, keepdims=True)
    var = np.einsum("ij,ij->i", patches, patches) / (patches.shape[1] - 1)
    patches /= np.sqrt(var + _NORM_EPS)[:, None]
    return patches


def learn_real_fields(images, patch_size, num_fields, num_patches, seed=0, *, max_iter=100):
    """K real receptive fields by k-means on normalized, ZCA-whitened random patches.

    `num_patches` patches are drawn uniformly over the images and the positions
    of whole patches. Deterministic for a given seed.
    """
    from sklearn.cluster import KMeans
    for name, value, low in (("patch_size", patch_size, 2), ("num_fields", num_fields, 1),
                             ("num_patches", num_patches, num_fields)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise TypeError(f"{name} must be an integer, not {value!r}")
        if value < low:
            raise ValueError(f"{name} = {value} is out of range: allowed {low} or more")
    images = _check_images(images, patch_size, 255)
    if not len(images):
        raise ValueError("images is an empty batch: nothing to learn from")
    n, h, w = images.shape
    rng = np.random.default_rng(seed)
    which = rng.integers(0, n, num_patches)
    rows = rng.integers(0, h - patch_size + 1, num_patches)
    cols = rng.integers(0, w - patch_size + 1, num_patches)
    windows = sliding_window_view(images, (patch_size, patch_size), axis=(1, 2))
    x = _normalize(windows[which, rows, cols].reshape(num_patches, -1).astype(np.float64))
    mean = x.mean(axis=0)
    eigval, eigvec = np.linalg.eigh(np.cov(x, rowvar=False))
    zca = (eigvec / np.sqrt(np.maximum(eigval, 0) + _ZCA_EPS)) @ eigvec.T
    km = KMeans(n_clusters=num_fields, n_init=1, max_iter=max_iter,
                random_state=seed).fit((x - mean) @ zca)
    return RealFields(km.cluster_centers_, mean, zca, patch_size)


def encode_real(images, fields):
    """(N, 4K) float32: triangle responses f_k = max(0, mean(z) - z_k), quadrant sums."""
    if not isinstance(fields, RealFields):
        raise TypeError(f"fields must be RealFields, not {type(fields).__name__}")
    wp, k = fields.patch_size, fields.num_fields
    images = _check_images(images, wp, 255)
    n, h, w = images.shape
    zca = fields.whitening.astype(np.float32)
    shift = (fields.mean @ fields.whitening).astype(np.float32)
    c = fields.centres
    # [y, |y|^2, 1] @ [-2 c^T; 1; |c|^2] = |y - c_k|^2, in one product
    to_dist = np.vstack([-2 * c.T, np.ones((1, k)), (c * c).sum(axis=1)[None]]).astype(np.float32)
    out = np.empty((n, 4 * k), np.float32)
    # BLAS threads only slow these thin products down (twice slower on 2 cores)
    with threadpool_limits(1, user_api="blas"):
        for part in _chunks(n, (h - wp + 1) * (w - wp + 1), k):
            out[part] = _real_part(images[part], wp, zca, shift, to_dist)
    return out


def _real_part(images, wp, zca, shift, to_dist):
    windows = sliding_window_view(images, (wp, wp), axis=(1, 2))
    n, ho, wo, t = windows.shape[:3] + (wp * wp,)
    x = _normalize(windows.reshape(-1, t).astype(np.float32))
    y = np.empty((len(x), t + 2), np.float32)
    np.matmul(x, zca, out=y[:, :t])
    y[:, :t] -= shift
    y[:, t] = np.einsum("ij,ij->i", y[:, :t], y[:, :t])
    y[:, t + 1] = 1
    z = y @ to_dist                                    # |y - c_k|^2
    np.sqrt(np.maximum(z, 0, out=z), out=z)
    np.subtract(z.mean(axis=1, keepdims=True), z, out=z)
    np.maximum(z, 0, out=z)                            # the triangle f_k
    return _pool(z.reshape(n, ho, wo, -1), images.shape[1:], wp, np.float64)


# -- binary1 and binary2: binary fields -------------------------------------------
def _batch_codes(images, params):
    """Patch codes (n, h-W+1, w-W+1) of a batch, by one model.binarize.patch_codes call."""
    n, h, w = images.shape
    wp = params.patch_size
    tall = np.zeros((n * h + wp - 1, w), images.dtype)    # stacked, W-1 spare rows
    tall[:n * h] = images.reshape(n * h, w)
    # the patches that straddle two images are computed and dropped
    return patch_codes(tall, params).reshape(n, h, -1)[:, :h - wp + 1]


def _encode_binary(images, dictionary, params, respond, table, dtype):
    """(N, 4K) quadrant sums in `dtype` of per-code responses.

    respond(codes) gives the (..., K) responses of an array of codes, table()
    the (2^T, K) responses of every code.
    """
    if not isinstance(dictionary, Dictionary):
        raise TypeError(f"dictionary must be a Dictionary, not {type(dictionary).__name__}")
    dictionary.check(params)
    wp, k = params.patch_size, params.num_fields
    images = _check_images(images, wp, params.pixel_max)
    n, h, w = images.shape
    per_image = (h - wp + 1) * (w - wp + 1)
    # one lookup per patch when the 2^T codes are fewer than the patches
    lut = None
    if ActivationTable.fits(params) and (1 << params.patch_bits) <= n * per_image:
        lut = table()
    out = np.empty((n, 4 * k), dtype)
    for part in _chunks(n, per_image, k):
        codes = _batch_codes(images[part], params)
        maps = respond(codes) if lut is None else lut[codes]
        out[part] = _pool(maps, (h, w), wp, dtype)
    return out


def _triangle(dv):
    """f_k = max(0, mean(DV) - DV_k) of distance vectors (..., K), float32."""
    dv = dv.astype(np.float32)
    return np.maximum(dv.mean(axis=-1, keepdims=True) - dv, 0)


def encode_binary1(images, dictionary, params):
    """(N, 4K) float32: real responses max(0, mean(DV) - DV_k) of binary fields, summed."""
    def respond(codes):
        return _triangle(distances(codes, dictionary))

    def table():
        return respond(np.arange(1 << params.patch_bits))

    sums = _encode_binary(images, dictionary, params, respond, table, np.float64)
    return sums.astype(np.float32)


def encode_binary2(images, dictionary, params):
    """(N, 4K) int64: the hardware's PFV bits counted per quadrant, saturated at fv_max."""
    k = params.num_fields

    def respond(codes):
        return unpack_pfv(pfv_of_codes(codes, dictionary, params), k)

    def table():
        return unpack_pfv(ActivationTable(dictionary, params).table, k)

    fv = _encode_binary(images, dictionary, params, respond, table, np.int64)
    return np.minimum(fv, params.fv_max)
