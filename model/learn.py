"""Learning binary receptive fields (paper section 3.1).

Random W x W patches are binarized against their own mean (the rule of the
hardware, model.binarize), k-means clusters the binary vectors, and the
centres are binarized (a weight >= 1/2 becomes 1) into K receptive fields.
Patches are counted per distinct code and clustered with those counts as
sample weights: the same k-means on a million patches, in seconds.
"""

import numpy as np

from .binarize import patch_codes
from .dictionary import Dictionary
from .images import TRAINING_IMAGES, training_images

__all__ = ["MAX_PATCHES", "sample_codes", "learn_dictionary"]

# patches sampled at most: 16 bytes each while they are drawn (800 MB)
MAX_PATCHES = 50_000_000


def sample_codes(images, params, num_patches, rng):
    """Codes of `num_patches` patches drawn uniformly over all patch positions."""
    code_maps = [patch_codes(img, params).reshape(-1) for img in images]
    sizes = np.array([c.size for c in code_maps])
    which = rng.choice(len(code_maps), size=num_patches, p=sizes / sizes.sum())
    out = np.empty(num_patches, np.uint64)
    for i, codes in enumerate(code_maps):
        picks = which == i
        out[picks] = codes[rng.integers(0, codes.size, picks.sum())]
    return out


def learn_dictionary(params, *, images=None, image_names=TRAINING_IMAGES,
                     num_patches=1_000_000, seed=0, max_iter=300):
    """K binary receptive fields by k-means on binarized random patches.

    Deterministic for a given seed; fields are ordered by how many patches
    their cluster holds, largest first.
    """
    from sklearn.cluster import KMeans
    if isinstance(num_patches, bool) or not isinstance(num_patches, (int, np.integer)) or \
            not params.num_fields <= num_patches <= MAX_PATCHES:
        raise ValueError(f"num_patches = {num_patches!r} is out of range: allowed "
                         f"{params.num_fields} (K) .. {MAX_PATCHES:,} (MAX_PATCHES)")
    rng = np.random.default_rng(seed)
    sources = list(image_names) if images is None else f"{len(images)} given images"
    images = training_images(image_names) if images is None else images
    codes = sample_codes(images, params, num_patches, rng)
    unique, counts = np.unique(codes, return_counts=True)
    if unique.size < params.num_fields:
        raise ValueError(f"only {unique.size} distinct patches: fewer than K = "
                         f"{params.num_fields}; give more or richer images")
    t = np.arange(params.patch_bits, dtype=np.uint64)
    points = ((unique[:, None] >> t) & np.uint64(1)).astype(np.float64)
    km = KMeans(n_clusters=params.num_fields, n_init=4, max_iter=max_iter,
                random_state=seed).fit(points, sample_weight=counts)
    weight = np.bincount(km.labels_, weights=counts, minlength=params.num_fields)
    order = np.argsort(-weight, kind="stable")
    bits = (km.cluster_centers_[order] >= 0.5).astype(np.uint64)
    fields = (bits << t).sum(axis=1, dtype=np.uint64)
    meta = {"method": "k-means on binarized random patches, centres binarized at 1/2",
            "num_patches": int(num_patches), "distinct_patches": int(unique.size),
            "seed": int(seed), "images": sources,
            "cluster_share": [round(float(w / counts.sum()), 6) for w in weight[order]],
            "distinct_fields": int(np.unique(fields).size)}
    return Dictionary(params.patch_size, fields, meta)
