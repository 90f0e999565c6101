"""Training a detector (see the package's docstring): augmented faces,
negatives and hard negatives mined with the core's own FVs."""

from dataclasses import replace

import numpy as np

from ...model import ActivationTable, QuantizedClassifier, extract_pfv, pool_features
from ...model.classify import train_classifier
from ...model.images import bundled_image, to_grey
from .detector import APPENDIX_SCALES, Detector, detect_many, margins, scale_plan

__all__ = ["face_training_set", "train_detector", "train_face_detector", "NEGATIVE_IMAGES",
           "MINING_FILES"]

MARGIN = 2                      # pixels of context around a training window

# Bundled images with no face in them: the source of negatives (camera and
# astronaut hold faces and are left out).
NEGATIVE_IMAGES = ("coffee", "chelsea", "coins", "moon", "page", "text", "brick", "grass",
                   "gravel", "rocket", "hubble_deep_field", "immunohistochemistry", "cell",
                   "clock", "china", "flower")
# The demo's negatives (train_face_detector): eight of them, 37 % of the pixels.
DEMO_NEGATIVES = ("coins", "page", "brick", "moon", "text", "cell", "clock", "grass")
# More face-free pictures that scikit-image ships (files of skimage.data, read
# as they are): scenes and shapes, a source of hard negatives only.
MINING_FILES = ("motorcycle_left.png", "motorcycle_right.png", "chessboard_GRAY.png",
                "horse.png", "logo.png")
# Hard negatives are also mined from a degraded copy of each picture: contrast
# scaled by 0.3..1 and Gaussian noise of up to 6 grey levels (dark, flat,
# noisy regions of a real frame, which clean pictures lack).
DEGRADED_CONTRAST, DEGRADED_NOISE = 0.3, 6.0


def _warp(image, out_side, *, zoom=1.0, angle=0.0, shift=(0.0, 0.0), mirror=False, noise=0.0,
          rng=None):
    """`image` (float, 0..1) scaled to fill out_side - 2*MARGIN pixels, then
    zoomed, rotated (degrees) and shifted (output pixels) about its centre,
    on an out_side x out_side uint8 canvas (edges reflected), plus Gaussian
    noise of `noise` grey levels."""
    from skimage.transform import AffineTransform, warp
    h, w = image.shape
    inner = out_side - 2 * MARGIN
    k = zoom * inner / w
    centre_in = np.array([(w - 1) / 2, (h - 1) / 2])
    centre_out = np.array([(out_side - 1) / 2 + shift[1], (out_side - 1) / 2 + shift[0]])
    t = np.deg2rad(angle)
    rot = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]) * k
    if mirror:
        rot = rot @ np.diag([-1.0, 1.0])
    matrix = np.eye(3)
    matrix[:2, :2] = rot
    matrix[:2, 2] = centre_out - rot @ centre_in
    out = warp(image, AffineTransform(matrix=matrix).inverse, output_shape=(out_side, out_side),
               mode="reflect", order=1) * 255
    if noise > 0:
        out = out + rng.normal(0, noise, out.shape)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def _crop(image, top, left, side, out_side):
    """A side x side square of a uint8 image (plus its share of the margin)
    resized to out_side x out_side."""
    from skimage.transform import resize
    inner = out_side - 2 * MARGIN
    pad = side * MARGIN / inner
    r0, c0 = int(np.floor(top - pad)), int(np.floor(left - pad))
    r1, c1 = int(np.ceil(top + side + pad)), int(np.ceil(left + side + pad))
    r0, c0 = max(0, r0), max(0, c0)
    patch = image[r0:r1, c0:c1].astype(float) / 255
    out = resize(patch, (out_side, out_side), anti_aliasing=True)
    return np.clip(np.round(out * 255), 0, 255).astype(np.uint8)


def _degrade(image, rng, noise=0.0, contrast=1.0):
    """A uint8 image with its contrast about its mean scaled by a random
    factor contrast..1 and Gaussian noise of 0..`noise` grey levels added
    (a darker or flatter, noisier shot); unchanged, no draw, at 0 and 1."""
    if noise <= 0 and contrast >= 1:
        return image
    out = image.astype(float)
    if contrast < 1:
        out = out.mean() + rng.uniform(contrast, 1.0) * (out - out.mean())
    if noise > 0:
        out = out + rng.normal(0, rng.uniform(0, noise), out.shape)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def face_training_set(window, *, copies=40, crops=4000, negatives=NEGATIVE_IMAGES, noise=0.0,
                      contrast=1.0, crop_noise=False, zoom=(0.9, 1.1), angle=12.0, shift=2.0,
                      seed=0):
    """(images (N, window + 4, window + 4) uint8, labels (N,)): augmented LFW
    faces (label 1) and LFW non-faces plus random crops of NEGATIVE_IMAGES
    (label 0; crops of the bundled images named in `negatives`). Each face
    gives `copies` copies: the face and its mirror image, then random zoom
    0.9..1.1, rotation -12..12 degrees, shift -2..2 pixels, mirrored or not,
    and Gaussian noise of 0..`noise` grey levels; the LFW non-faces likewise,
    and the crops too with `crop_noise`. `contrast` < 1 scales each image's
    contrast by a random factor contrast..1 (did not help on the benchmark).
    train_detector passes noise = 4 with crop_noise: faces and non-faces
    equally noisy (noisy faces alone teach the SVM that noise is a face)."""
    from skimage.data import lfw_subset
    rng = np.random.default_rng(seed)
    lfw = lfw_subset()
    faces, others = lfw[:100], lfw[100:]
    side = window + 2 * MARGIN
    images, labels = [], []
    for face in faces:
        images.append(_warp(face, side))
        images.append(_warp(face, side, mirror=True))
        for _ in range(copies - 2):
            images.append(_degrade(_warp(face, side, zoom=rng.uniform(*zoom),
                                         angle=rng.uniform(-angle, angle),
                                         shift=rng.uniform(-shift, shift, 2),
                                         mirror=bool(rng.integers(2)),
                                         noise=rng.uniform(0, noise) if noise else 0.0,
                                         rng=rng), rng, contrast=contrast))
    labels += [1] * len(images)
    for other in others:
        for mirror in (False, True):
            for _ in range(2):
                images.append(_degrade(_warp(other, side, zoom=rng.uniform(0.9, 1.1),
                                             angle=rng.uniform(-12, 12), mirror=mirror,
                                             noise=rng.uniform(0, noise) if noise else 0.0,
                                             rng=rng), rng, contrast=contrast))
    pictures = [bundled_image(n) for n in negatives]
    for n in range(crops):
        pic = pictures[n % len(pictures)]
        big = min(pic.shape) - 1
        s = int(rng.integers(window // 2, max(window // 2 + 1, min(4 * window, big))))
        top, left = rng.integers(0, pic.shape[0] - s + 1), rng.integers(0, pic.shape[1] - s + 1)
        images.append(_degrade(_crop(pic, top, left, s, side), rng,
                               noise=noise if crop_noise else 0.0, contrast=contrast))
    labels += [0] * (len(images) - len(labels))
    return np.stack(images), np.array(labels, np.int64)


def _fvs(images, dictionary, params):
    """FVs of the inner window of each training image (its one request)."""
    table = ActivationTable(dictionary, params) if ActivationTable.fits(params) else None
    side = images.shape[1]
    rect = [[MARGIN, MARGIN, side - MARGIN - 1, side - MARGIN - 1]]
    return np.concatenate([pool_features(extract_pfv(im, dictionary, params, table=table),
                                         rect, params) for im in images])


def _score_scale(classifier, training):
    """The factor between the float margin and (L1 - L0) / 2."""
    w = training.svm.coef_[0] / training.std
    return float(np.abs(np.asarray(classifier.coefs[1])).max() / np.abs(w).max())


def train_detector(dictionary, params, *, window=32, scales=APPENDIX_SCALES, step=8,
                   copies=40, crops=4000, negatives=NEGATIVE_IMAGES, noise=4.0,
                   mining_files=MINING_FILES, degraded=True, hard_rounds=3,
                   hard_per_image=150, c=0.1, threshold=0.0, overlap=0.3, seed=0,
                   verbose=None):
    """A face Detector trained on the LFW subset (see the module docstring),
    and a report dict: sample counts, training accuracy, per-round hard
    negatives. `params` gives K, W, the sparsity and the class matrix widths.
    Hard negatives come from the pictures of `negatives` and of
    `mining_files` (skimage.data files) and, with `degraded`, a degraded copy
    of each; the FVs of all their windows are extracted once, by one core."""
    import time
    start = time.perf_counter()
    for name, value in (("copies", copies), ("crops", crops), ("hard_rounds", hard_rounds),
                        ("hard_per_image", hard_per_image)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f"{name} = {value!r} is out of range: allowed an integer >= 0")
    for name, value, allowed, ok in (("noise", noise, ">= 0", lambda v: v >= 0),
                                     ("c", c, "> 0", lambda v: v > 0)):
        if not (isinstance(value, (int, float)) and np.isfinite(value) and ok(value)):
            raise ValueError(f"{name} = {value!r} is out of range: allowed a number {allowed}")
    dictionary.check(params)
    feature_len = 4 * dictionary.num_fields
    plan = Detector(dictionary, QuantizedClassifier(np.zeros((2, feature_len), np.int64),
                                                    np.zeros(2, np.int64), np.array([0, 1])),
                    1.0, window=window, scales=tuple(scales), step=step, threshold=threshold,
                    overlap=overlap, coef_bits=params.coef_bits, bias_bits=params.bias_bits,
                    sparsity=params.sparsity)          # the search plan, not yet a classifier
    params = plan.core_params(base=params)
    images, labels = face_training_set(window, copies=copies, crops=crops,
                                       negatives=negatives, noise=noise, crop_noise=True,
                                       seed=seed)
    fvs = _fvs(images, dictionary, params)
    report = {"positives": int(labels.sum()), "negatives": int((labels == 0).sum()),
              "hard_negatives": []}
    log = verbose or (lambda msg: None)
    log(f"training set: {report['positives']} faces, {report['negatives']} non-faces "
        f"({time.perf_counter() - start:.1f} s)")
    windows = _window_fvs(plan, _mining_pictures(negatives, mining_files, degraded, seed),
                          params) if hard_rounds > 0 else []
    detector = None
    for round_ in range(hard_rounds + 1):
        training = _train_quiet(fvs, labels, params, c, seed)
        detector = replace(plan, classifier=training.quantized,
                           score_scale=_score_scale(training.quantized, training))
        acc = training.accuracy(fvs, labels)
        log(f"round {round_}: training accuracy {acc['accuracy_quantized']:.4f} "
            f"({time.perf_counter() - start:.1f} s)")
        if round_ == hard_rounds:
            break
        hard = _hard_negatives(detector, windows, hard_per_image, feature_len)
        report["hard_negatives"].append(int(len(hard)))
        log(f"round {round_}: {len(hard)} hard negatives")
        if not len(hard):
            break
        fvs = np.concatenate([fvs, hard])
        labels = np.concatenate([labels, np.zeros(len(hard), np.int64)])
    report.update(acc)
    report["seconds"] = round(time.perf_counter() - start, 1)
    meta = {"trained_on": "skimage.data.lfw_subset (augmented) + negatives of "
                          + ", ".join(negatives) + "; hard negatives also of "
                          + ", ".join(mining_files)
                          + (" and degraded copies" if degraded else ""),
            "mining_files": list(mining_files), "degraded": degraded,
            "c": c, "copies": copies, "crops": crops, "noise": noise,
            "hard_rounds": hard_rounds,
            "hard_per_image": hard_per_image, "seed": seed, **report}
    return replace(detector, meta=meta), report


def _train_quiet(fvs, labels, params, c, seed):
    from sklearn.exceptions import ConvergenceWarning
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return train_classifier(fvs, labels, params, c=c, max_iter=1000, seed=seed)


def _mining_pictures(negatives, files, degraded, seed):
    """The face-free pictures of hard-negative mining: the bundled images named
    in `negatives`, the skimage.data files named in `files`, and with
    `degraded` a degraded copy of each (_degrade: DEGRADED_CONTRAST,
    DEGRADED_NOISE)."""
    from pathlib import Path
    import skimage.data
    from skimage.io import imread
    folder = Path(skimage.data.__file__).parent
    pictures = [bundled_image(n) for n in negatives] + \
        [to_grey(imread(folder / name)) for name in files]
    if degraded:
        rng = np.random.default_rng(seed + 1)
        pictures += [_degrade(p, rng, DEGRADED_NOISE, DEGRADED_CONTRAST) for p in pictures]
    return pictures


def _window_fvs(detector, pictures, params):
    """FVs of every window of each picture at every scale of `detector`, from
    one model core (one process() call per picture). The dictionary does not
    change between rounds of hard-negative mining, so neither do these: each
    round only scores them again (_hard_negatives)."""
    shapes = {fs for pic in pictures for fs in scale_plan(pic.shape, detector).frames}
    core = detector.open("model", detector.core_params(sorted(shapes), base=params))
    dtype = np.min_scalar_type(params.fv_max)
    out = []
    for pic in pictures:
        _, (score, _, _, fvs) = detect_many(core, detector, [pic], return_windows=True,
                                            nms=False, threshold=np.inf, want_fv=True)[0]
        out.append(fvs[np.isfinite(score)].astype(dtype))       # windows without an error
    return out


def _hard_negatives(detector, windows, per_image, feature_len):
    """FVs of the highest-scoring windows (margin > -1) of each face-free
    image (`windows`: _window_fvs of each), by the margins of `detector`."""
    out = [np.zeros((0, feature_len), np.int64)]
    for fvs in windows:
        score = margins(detector, detector.classifier.likelihoods(fvs))
        top = np.argsort(-score, kind="stable")[:per_image]
        out.append(fvs[top[score[top] > -1.0]].astype(np.int64))
    return np.concatenate(out)


def train_face_detector(dictionary, params, *, seed=0):
    """A face Detector (32 x 32 windows, the Appendix's scales) for the demo,
    and its training figures: train_detector's, smaller and faster (10
    copies of each face, 1,000 crops, one round of hard negatives, the
    negatives from DEMO_NEGATIVES only: no MINING_FILES, no degraded copies)."""
    detector, report = train_detector(dictionary, params, seed=seed, copies=10, crops=1000,
                                      negatives=DEMO_NEGATIVES, mining_files=(),
                                      degraded=False, hard_rounds=1)
    keys = ("positives", "negatives", "hard_negatives", "accuracy_float",
            "accuracy_quantized", "label_disagreement", "seconds")
    return detector, {k: report[k] for k in keys}
