"""Sliding-window detection on the PFV volume: a face detector for the demo.

The detector is the core's own path: each window is one request (its FV over
four quadrants) classified by the class matrix. Training data: scikit-image's
LFW subset (100 faces, 100 non-faces, 25 x 25), resized to the window and
augmented with shifted and mirrored copies; each training image is pooled as
one whole-window request over its own PFV volume.
"""

import numpy as np

from .classify import train_classifier
from .extract import extract_pfv
from .pool import pool_features

__all__ = ["sliding_windows", "train_face_detector", "non_maximum_suppression"]


def sliding_windows(shape, window, step):
    """(N, 4) inclusive corners of window x window boxes every `step` pixels."""
    h, w = shape
    return np.array([[r, c, r + window - 1, c + window - 1]
                     for r in range(0, h - window + 1, step)
                     for c in range(0, w - window + 1, step)], np.int64).reshape(-1, 4)


def _window_fvs(images, dictionary, params):
    from .extract import ActivationTable
    table = ActivationTable(dictionary, params)
    side = images.shape[1]
    rect = [[0, 0, side - 1, side - 1]]
    return np.concatenate([pool_features(extract_pfv(im, dictionary, params, table=table),
                                         rect, params) for im in images])


def train_face_detector(dictionary, params, *, window=32, seed=0):
    """A two-class QuantizedClassifier (row 1 = face) for window x window boxes,
    and its training accuracy (float, quantized)."""
    from skimage.data import lfw_subset
    from skimage.transform import resize
    faces = lfw_subset()                               # 100 faces then 100 non-faces
    labels = np.r_[np.ones(100, int), np.zeros(100, int)]
    pad = window + 4
    big = np.stack([(resize(im, (pad, pad), anti_aliasing=True) * 255).astype(np.uint8)
                    for im in faces])
    images, tags = [], []
    for dr, dc in ((2, 2), (0, 2), (4, 2), (2, 0), (2, 4)):
        crop = big[:, dr:dr + window, dc:dc + window]
        images += [crop, crop[:, :, ::-1]]
        tags += [labels, labels]
    images, tags = np.concatenate(images), np.concatenate(tags)
    fvs = _window_fvs(images, dictionary, params)
    training = train_classifier(fvs, tags, params, c=0.01, max_iter=20000, seed=seed)
    return training.quantized, training.accuracy(fvs, tags)


def non_maximum_suppression(rects, scores, overlap=0.3):
    """Indices of the boxes kept, best first: a box is dropped when it overlaps
    a better one by more than `overlap` of the smaller area."""
    rects, scores = np.asarray(rects), np.asarray(scores)
    order, keep = list(np.argsort(-scores, kind="stable")), []
    while order:
        best = order.pop(0)
        keep.append(best)
        r0, c0, r1, c1 = rects[best]
        rest = []
        for n in order:
            a0, b0, a1, b1 = rects[n]
            inter = max(0, min(r1, a1) - max(r0, a0) + 1) * max(0, min(c1, b1) - max(c0, b0) + 1)
            small = min((r1 - r0 + 1) * (c1 - c0 + 1), (a1 - a0 + 1) * (b1 - b0 + 1))
            if inter <= overlap * small:
                rest.append(n)
        order = rest
    return keep
