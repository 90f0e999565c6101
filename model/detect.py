"""Multi-scale sliding-window detection on the core (supplementary section 1).

A `Detector` is what the core needs to find one kind of object: a dictionary,
a two-row class matrix (row 1 = the object) and the search plan. Detection
runs only through the host driver (brfcore.driver: load_dictionary,
load_classifier, process), so it gives the same boxes on every backend:

    scale space   the frame resized by image_scale * s for each s in `scales`
                  (the Appendix: 1.2, 1, 0.8, 0.6), each resized frame one
                  frame of one process() call: "Images are downsampled for
                  search in larger scales" (main text section 3);
    windows       window x window requests every `step` pixels of each
                  resized frame (the Appendix: 32 x 32, 8 pixels), so an
                  object of window / (image_scale * s) pixels fills one;
    score         the margin (L1 - L0) / (2 * score_scale) of the core's two
                  likelihoods: the float SVM's decision value up to rounding;
    suppression   a box is dropped when it overlaps a better one by more than
                  `overlap` of the smaller box (non_maximum_suppression).

The alternative plan, mode "windows", sends one frame (resized by
image_scale only) with windows of side round(window / s) every round(step /
s) pixels: one PFV volume for all scales, fewer pixels through the core. A
window's quadrant counts grow with its area a, so its margin is taken as
(m - b) * a0 / a + b (b: the bias part of the margin, a0 = window^2), the
linear response of an area-normalized FV. The PFVs themselves are not scale
invariant (a 4 x 4 patch sees a finer texture on a larger face), which is why
"frames", the paper's plan, is the default; `brfcore bench detect --mode`
measures both.

Training (`train_detector`): scikit-image's LFW subset (100 faces, 100
non-faces, 25 x 25). The faces are augmented with shifted, rotated, scaled and
mirrored copies, as the paper did for its crossroads, and with Gaussian noise
of up to 4 grey levels; the negatives are the LFW non-faces, random crops of
the bundled face-free images (NEGATIVE_IMAGES), both with the same noise, and,
over `hard_rounds` rounds, hard negatives: the windows that the detector of
the previous round scores highest, taken from the FVs the core returns for
the face-free pictures (NEGATIVE_IMAGES, MINING_FILES and a degraded copy of
each: lower contrast, more noise). Each training image is warped to the
window plus a margin of 2 pixels and pooled as the one request of its inner
window, so every PFV of it sees real pixels, as in a frame. The classifier is
the project's linear SVM (model.classify).

Why `david` was hard (brfcore bench detect): its faces scored fine, but the
windows on David's plaid shirt, on flat dark or over-exposed walls scored
higher than many faces. Training had clean (noise-free) faces and clean
negatives, and no frame-like flat noisy regions; the noise on faces and
negatives alike, the degraded mining copies and the scenes of MINING_FILES
(C = 0.1 for the larger negative set) took david's AP from 0.33 to about
0.5 with faceocc's kept.

Scoring (`centre_hits`, `precision_recall`): the paper's conservative
criterion. A detection is correct if its centre falls inside a true object;
an object is found if its centre falls inside a detection.
"""

import json
from dataclasses import dataclass, field, replace

import numpy as np

from ..params import CoreParams
from .classify import QuantizedClassifier, scale_dot_product, train_classifier
from .dictionary import Dictionary
from .extract import ActivationTable, extract_pfv
from .fileformat import JsonFile, read_document
from .pool import pool_features

__all__ = ["Detector", "Detections", "DETECTOR_FORMAT", "NEGATIVE_IMAGES", "MINING_FILES",
           "sliding_windows",
           "scale_plan", "detect", "detect_many", "non_maximum_suppression",
           "train_detector", "train_face_detector", "face_training_set", "default_detector",
           "centre_hits", "precision_recall", "average_precision"]

DETECTOR_FORMAT = "brfcore-detector"
DETECTOR_VERSION = 1
APPENDIX_SCALES = (1.2, 1.0, 0.8, 0.6)
MODES = ("frames", "windows")
MARGIN = 2                      # pixels of context around a training window

# Bundled images with no face in them: the source of negatives (camera and
# astronaut hold faces and are left out).
NEGATIVE_IMAGES = ("coffee", "chelsea", "coins", "moon", "page", "text", "brick", "grass",
                   "gravel", "rocket", "hubble_deep_field", "immunohistochemistry", "cell",
                   "clock", "china", "flower")
# More face-free pictures that scikit-image ships (files of skimage.data, read
# as they are): scenes and shapes, a source of hard negatives only.
MINING_FILES = ("motorcycle_left.png", "motorcycle_right.png", "chessboard_GRAY.png",
                "horse.png", "logo.png")
# Hard negatives are also mined from a degraded copy of each picture: contrast
# scaled by 0.3..1 and Gaussian noise of up to 6 grey levels (dark, flat,
# noisy regions of a real frame, which clean pictures lack).
DEGRADED_CONTRAST, DEGRADED_NOISE = 0.3, 6.0


def sliding_windows(shape, window, step):
    """(N, 4) inclusive corners of window x window boxes every `step` pixels."""
    h, w = shape
    rows = np.arange(0, h - window + 1, step)
    cols = np.arange(0, w - window + 1, step)
    r, c = np.meshgrid(rows, cols, indexing="ij")
    r, c = r.reshape(-1), c.reshape(-1)
    return np.stack([r, c, r + window - 1, c + window - 1], 1).astype(np.int64).reshape(-1, 4)


# -- the detector ------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Detector(JsonFile):
    """A dictionary, a two-row class matrix (row 1 = object) and the search plan.

    Parameters
    ----------
    dictionary : Dictionary
    classifier : QuantizedClassifier
        Two rows; row 1 the object, row 0 the background.
    score_scale : float
        The factor between the SVM's weights and the integer class matrix:
        margin = (L1 - L0) / (2 * score_scale).
    window : int
        Side of a window in a resized frame, in pixels (the training size).
    scales : tuple of float
        Resize factors of the scale space.
    step : int
        Pixels between windows in a resized frame.
    threshold : float
        Margin at and above which a window is a detection.
    overlap : float
        Non-maximum suppression: share of the smaller box above which the
        weaker of two boxes is dropped.
    coef_bits, bias_bits : int
        The class matrix's widths (CoreParams) it was quantized for.
    sparsity : float
        The activation rule's m (CoreParams.sparsity) it was trained with.
    """

    dictionary: Dictionary
    classifier: QuantizedClassifier
    score_scale: float
    window: int = 32
    scales: tuple = APPENDIX_SCALES
    step: int = 8
    threshold: float = 0.0
    overlap: float = 0.3
    coef_bits: int = CoreParams.coef_bits         # the core's defaults: one source
    bias_bits: int = CoreParams.bias_bits
    sparsity: float = CoreParams.sparsity
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        if not isinstance(self.dictionary, Dictionary):
            raise TypeError(f"dictionary must be a Dictionary, not "
                            f"{type(self.dictionary).__name__}")
        if not isinstance(self.classifier, QuantizedClassifier):
            raise TypeError(f"classifier must be a QuantizedClassifier, not "
                            f"{type(self.classifier).__name__}")
        coefs = np.asarray(self.classifier.coefs)
        if coefs.shape != (2, 4 * self.dictionary.num_fields):
            raise ValueError(f"the class matrix must be (2, 4K) = (2, "
                             f"{4 * self.dictionary.num_fields}), not {coefs.shape}")
        if isinstance(self.window, bool) or not isinstance(self.window, int) or \
                not 2 <= self.window <= 4096:
            raise ValueError(f"window = {self.window!r} is out of range: allowed 2..4096")
        if isinstance(self.step, bool) or not isinstance(self.step, int) or self.step < 1:
            raise ValueError(f"step = {self.step!r} is out of range: allowed an integer >= 1")
        scales = tuple(float(s) for s in self.scales)
        if not scales or min(scales) <= 0:
            raise ValueError(f"scales = {self.scales!r}: allowed one or more factors > 0")
        object.__setattr__(self, "scales", scales)
        if not 0 <= self.overlap <= 1:
            raise ValueError(f"overlap = {self.overlap} is out of range: allowed 0..1")
        if not self.score_scale > 0:
            raise ValueError(f"score_scale = {self.score_scale} is out of range: allowed > 0")

    @property
    def num_fields(self):
        return self.dictionary.num_fields

    def window_side(self, scale):
        """Side of the windows of scale factor `scale` in mode "windows" (one
        frame): round(window / scale), at least 2."""
        return max(2, int(round(self.window / scale)))

    def core_params(self, shapes=(), *, base=None):
        """CoreParams that fit this detector and frames of `shapes` (rows,
        cols): `base` (default CoreParams()) with K, W, at least J = 2 and the
        class matrix widths of the detector, its frame and request limits
        raised where the frames or the windows of either mode need more."""
        base = CoreParams() if base is None else base
        rows = max([base.max_height] + [s[0] for s in shapes])
        cols = max([base.max_width] + [s[1] for s in shapes])
        side = max([self.window] + [self.window_side(s) for s in self.scales])
        quadrant = max(base.max_quadrant, (side + 1) // 2)
        return base.replace(num_fields=self.num_fields, patch_size=self.dictionary.patch_size,
                            num_classes=max(2, base.num_classes),     # replace() checks it
                            coef_bits=self.coef_bits, bias_bits=self.bias_bits,
                            sparsity=self.sparsity, max_width=cols, max_height=rows,
                            max_quadrant=quadrant, band_lines=None,
                            fv_bits=None)

    def open(self, backend="model", params=None, **options):
        """A core (brfcore.driver.open_core) with this detector loaded."""
        from ..driver import open_core
        params = self.core_params() if params is None else params
        core = open_core(backend, params, **options)
        core.load_dictionary(self.dictionary)
        core.load_classifier(self.classifier)
        return core

    # -- file format ---------------------------------------------------------------------
    def to_json(self):
        doc = {"format": DETECTOR_FORMAT, "version": DETECTOR_VERSION,
               "window": self.window, "scales": list(self.scales), "step": self.step,
               "threshold": self.threshold, "overlap": self.overlap,
               "score_scale": self.score_scale, "coef_bits": self.coef_bits,
               "bias_bits": self.bias_bits, "sparsity": self.sparsity,
               "classifier": {"coefs": np.asarray(self.classifier.coefs).tolist(),
                              "bias": np.asarray(self.classifier.bias).tolist(),
                              "classes": np.asarray(self.classifier.classes).tolist()},
               "dictionary": json.loads(self.dictionary.to_json()),
               "meta": self.meta}
        return json.dumps(doc, separators=(",", ":"))

    @classmethod
    def from_json(cls, text):
        doc = read_document(text, DETECTOR_FORMAT, DETECTOR_VERSION, "detector")
        try:
            c = doc["classifier"]
            classifier = QuantizedClassifier(np.array(c["coefs"], np.int64),
                                             np.array(c["bias"], np.int64),
                                             np.array(c["classes"]))
            dictionary = Dictionary.from_json(json.dumps(doc["dictionary"]))
            return cls(dictionary, classifier, float(doc["score_scale"]),
                       window=int(doc["window"]), scales=tuple(doc["scales"]),
                       step=int(doc["step"]), threshold=float(doc["threshold"]),
                       overlap=float(doc["overlap"]), coef_bits=int(doc["coef_bits"]),
                       bias_bits=int(doc["bias_bits"]), sparsity=float(doc["sparsity"]),
                       meta=doc.get("meta", {}))
        except (KeyError, TypeError) as e:
            raise ValueError(f"corrupt detector file: {type(e).__name__}: {e}") from None


def default_detector():
    """The bundled face detector (brfcore/data/face_detector.json): K = 400
    (a dictionary learned by model.learn with its defaults, seed 0), made by
    `brfcore train-detector` with its defaults (train_detector's: 40 copies
    of each face, 4,000 random crops, noise of up to 4 grey levels, 3 rounds
    of up to 150 hard negatives per picture of NEGATIVE_IMAGES, MINING_FILES
    and their degraded copies, C = 0.1)."""
    from importlib import resources
    text = resources.files("brfcore").joinpath("data/face_detector.json").read_text()
    return Detector.from_json(text)


# -- detection ---------------------------------------------------------------------------
@dataclass
class Detections:
    """Boxes in the input image, best first: (N, 4) inclusive corners (r0,
    c0, r1, c1), their margins and the scale factor that found each."""
    boxes: np.ndarray
    scores: np.ndarray
    scales: np.ndarray

    def __len__(self):
        return len(self.scores)


def _resize(image, shape):
    from skimage.transform import resize
    if tuple(shape) == image.shape:
        return image
    out = resize(image, shape, anti_aliasing=shape[0] < image.shape[0], preserve_range=True)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


@dataclass
class _Plan:
    frames: list                # the frames sent, one per scale ("frames") or one
    requests: list              # (N, 4) per frame
    boxes: list                 # (N, 4) float corners in input pixels per frame
    scales: list                # (N,) the scale factor of each request per frame
    areas: list                 # (N,) window area / window^2 per frame


def scale_plan(shape, detector, *, image_scale=1.0, mode="frames"):
    """The frames' shapes, requests and their boxes in the input image: a
    _Plan whose `frames` holds the resized shapes (rows, cols)."""
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r}: allowed {', '.join(MODES)}")
    if not image_scale > 0:
        raise ValueError(f"image_scale = {image_scale} is out of range: allowed > 0")
    h, w = shape
    plan = _Plan([], [], [], [], [])
    w0 = detector.window

    def add(frame_shape, factor, side, step, scale):
        rects = sliding_windows(frame_shape, side, step)
        plan.requests.append(rects)
        plan.boxes.append(np.c_[rects[:, :2] / factor, (rects[:, 2:] + 1) / factor - 1])
        plan.scales.append(np.full(len(rects), scale))
        plan.areas.append(np.full(len(rects), (side / w0) ** 2))

    if mode == "frames":
        for s in detector.scales:
            f = image_scale * s
            fs = (max(1, int(round(h * f))), max(1, int(round(w * f))))
            plan.frames.append(fs)
            add(fs, np.array([fs[0] / h, fs[1] / w]), w0, detector.step, s)
    else:
        fs = (max(1, int(round(h * image_scale))), max(1, int(round(w * image_scale))))
        plan.frames.append(fs)
        factor = np.array([fs[0] / h, fs[1] / w])
        rects, boxes, scales, areas = [], [], [], []
        for s in detector.scales:
            add(fs, factor, detector.window_side(s), max(1, int(round(detector.step / s))), s)
            rects.append(plan.requests.pop())
            boxes.append(plan.boxes.pop())
            scales.append(plan.scales.pop())
            areas.append(plan.areas.pop())
        plan.requests, plan.boxes = [np.concatenate(rects)], [np.concatenate(boxes)]
        plan.scales, plan.areas = [np.concatenate(scales)], [np.concatenate(areas)]
    return plan


def margins(detector, likelihoods, areas=None):
    """The SVM margin of each request from the core's two likelihoods (N, 2);
    with `areas` (window area / window^2), the area-normalized margin."""
    lk = np.asarray(likelihoods, np.int64)
    raw = (lk[:, 1] - lk[:, 0]) / (2.0 * detector.score_scale)
    if areas is None:
        return raw
    bias = np.asarray(detector.classifier.bias, np.int64)
    b = (bias[1] - bias[0]) / (2.0 * detector.score_scale)
    return scale_dot_product(raw, b, np.asarray(areas, float))


def _frames_of(image, plan):
    return [_resize(image, fs) for fs in plan.frames]


def detect(core, detector, image, *, image_scale=1.0, mode="frames", threshold=None,
           nms=True, return_windows=False):
    """Detections of `detector` in a 2-D uint8 image, computed by `core` (a
    driver from brfcore.driver.open_core with the detector loaded).

    Every window's likelihoods come from one core.process() call (one frame
    per scale, or one frame in mode "windows"); the host turns them into
    margins, keeps those >= threshold (default: the detector's) and
    suppresses overlaps. With return_windows, also (margins, boxes, scales)
    of every window."""
    return detect_many(core, detector, [image], image_scale=image_scale, mode=mode,
                       threshold=threshold, nms=nms, return_windows=return_windows)[0]


def detect_many(core, detector, images, *, image_scale=1.0, mode="frames", threshold=None,
                nms=True, return_windows=False, want_fv=False):
    """detect() of each image; one process() call per image."""
    threshold = detector.threshold if threshold is None else threshold
    out = []
    for image in images:
        image = np.asarray(image)
        if image.ndim != 2 or image.dtype != np.uint8:
            raise ValueError(f"an image must be 2-D uint8 (grey), not {image.shape} "
                             f"{image.dtype}")
        plan = scale_plan(image.shape, detector, image_scale=image_scale, mode=mode)
        frames = _frames_of(image, plan)
        results = core.process(frames, plan.requests, want_fv=want_fv)
        score = np.concatenate([
            margins(detector, r.likelihoods, None if mode == "frames" else a)
            for r, a in zip(results, plan.areas)]) if results else np.zeros(0)
        errors = np.concatenate([r.errors for r in results])
        score[errors != 0] = -np.inf
        boxes = np.concatenate(plan.boxes)
        scales = np.concatenate(plan.scales)
        hits = np.flatnonzero((score >= threshold) & (errors == 0))
        order = hits[np.argsort(-score[hits], kind="stable")]
        if nms and len(order):
            order = order[non_maximum_suppression(boxes[order], score[order],
                                                  detector.overlap)]
        found = Detections(np.round(boxes[order]).astype(np.int64), score[order], scales[order])
        if return_windows:
            fvs = np.concatenate([r.fvs for r in results]) if want_fv else None
            out.append((found, (score, boxes, scales, fvs)))
        else:
            out.append(found)
    return out


def non_maximum_suppression(rects, scores, overlap=0.3):
    """Indices of the boxes kept, best first: a box is dropped when it overlaps
    a better one by more than `overlap` of the smaller area."""
    rects, scores = np.asarray(rects, float).reshape(-1, 4), np.asarray(scores, float)
    order = np.argsort(-scores, kind="stable")
    r0, c0, r1, c1 = rects.T
    area = (r1 - r0 + 1) * (c1 - c0 + 1)
    alive = np.ones(len(order), bool)
    keep = []
    for i, best in enumerate(order):
        if not alive[i]:
            continue
        keep.append(int(best))
        rest = order[i + 1:]
        inter = np.maximum(0, np.minimum(r1[best], r1[rest]) - np.maximum(r0[best], r0[rest])
                           + 1) * \
            np.maximum(0, np.minimum(c1[best], c1[rest]) - np.maximum(c0[best], c0[rest]) + 1)
        alive[i + 1:] &= inter <= overlap * np.minimum(area[best], area[rest])
    return keep


# -- the conservative criterion -----------------------------------------------------------
def _centres(boxes):
    boxes = np.asarray(boxes, float).reshape(-1, 4)
    return (boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2


def _inside(rows, cols, boxes):
    """(len(rows), len(boxes)) bool: point n inside box m (inclusive corners)."""
    boxes = np.asarray(boxes, float).reshape(-1, 4)
    return ((rows[:, None] >= boxes[None, :, 0]) & (rows[:, None] <= boxes[None, :, 2]) &
            (cols[:, None] >= boxes[None, :, 1]) & (cols[:, None] <= boxes[None, :, 3]))


def centre_hits(detections, truths):
    """(correct, found): correct[n] if detection n's centre lies inside a true
    box; found[m] if true box m's centre lies inside a detection. Boxes are
    (r0, c0, r1, c1) inclusive."""
    dr, dc = _centres(detections)
    tr, tc = _centres(truths)
    return _inside(dr, dc, truths).any(axis=1), _inside(tr, tc, detections).any(axis=1)


def precision_recall(per_image):
    """The precision-recall curve over images, by the conservative criterion.

    `per_image`: [(detection boxes (N, 4), scores (N,), true boxes (M, 4))].
    A detection at threshold t is one with score >= t. Returns a dict:
    thresholds (descending, one per distinct score), precision, recall (at
    each), and average_precision = sum over thresholds of (R_i - R_{i-1}) P_i.
    """
    scores, correct, best = [], [], []
    total = 0
    for boxes, s, truths in per_image:
        s = np.asarray(s, float).reshape(-1)
        truths = np.asarray(truths, float).reshape(-1, 4)
        boxes = np.asarray(boxes, float).reshape(-1, 4)
        dr, dc = _centres(boxes)
        correct.append(_inside(dr, dc, truths).any(axis=1))
        scores.append(s)
        tr, tc = _centres(truths)
        inside = _inside(tr, tc, boxes)                       # (M, N)
        best.append(np.where(inside, s[None, :], -np.inf).max(axis=1, initial=-np.inf))
        total += len(truths)
    scores = np.concatenate(scores) if scores else np.zeros(0)
    correct = np.concatenate(correct) if correct else np.zeros(0, bool)
    best = np.concatenate(best) if best else np.zeros(0)
    thresholds = np.unique(scores)[::-1]
    order = np.argsort(-scores, kind="stable")
    # detections with score >= t: a prefix of the descending order
    counts = np.searchsorted(-scores[order], -thresholds, side="right")
    hits = np.concatenate([[0], np.cumsum(correct[order])])[counts]
    precision = hits / np.maximum(counts, 1)
    found = np.sort(best)[::-1]
    recall = np.searchsorted(-found, -thresholds, side="right") / max(total, 1)
    return {"thresholds": thresholds, "precision": precision, "recall": recall,
            "average_precision": average_precision(precision, recall), "objects": total,
            "detections": int(len(scores))}


def average_precision(precision, recall):
    """sum_i (R_i - R_{i-1}) P_i over operating points by falling threshold."""
    precision, recall = np.asarray(precision, float), np.asarray(recall, float)
    if not len(recall):
        return 0.0
    return float(np.sum(np.diff(np.r_[0.0, recall]) * precision))


# -- training ------------------------------------------------------------------------------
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
    from .images import bundled_image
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
    from .images import bundled_image, to_grey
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


def train_face_detector(dictionary, params, *, window=32, seed=0):
    """A two-class QuantizedClassifier (row 1 = face) for window x window boxes,
    and its training accuracy (float, quantized): train_detector's, smaller
    (no hard negatives), for the demo."""
    detector, report = train_detector(dictionary, params, window=window, seed=seed, copies=10,
                                      crops=1000, hard_rounds=0)
    keys = ("accuracy_float", "accuracy_quantized", "label_disagreement")
    return detector.classifier, {k: report[k] for k in keys}
