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

Scoring (`centre_hits`, `precision_recall`): the paper's conservative
criterion. A detection is correct if its centre falls inside a true object;
an object is found if its centre falls inside a detection.
"""

import json
from dataclasses import dataclass, field

import numpy as np

from ...driver import open_core
from ...model import Dictionary, QuantizedClassifier
from ...model.classify import scale_dot_product
from ...model.fileformat import JsonFile, read_document
from ...model.core import CHUNK
from ...model.images import resize
from ...model.pool import POOL_BYTES, sliding_windows
from ...params import CoreParams

__all__ = ["Detector", "Detections", "DetectionStep", "DETECTOR_FORMAT", "APPENDIX_SCALES",
           "MODES", "MODEL_BYTES", "MAX_SIDE", "model_bytes", "check_memory", "scale_plan", "margins", "detection_step", "detections_of", "detect",
           "detect_many", "non_maximum_suppression", "default_detector"]

DETECTOR_FORMAT = "brfcore-detector"
DETECTOR_VERSION = 1
APPENDIX_SCALES = (1.2, 1.0, 0.8, 0.6)
MODES = ("frames", "windows")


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
            classifier = QuantizedClassifier(_numbers(c["coefs"], "coefs"),
                                             _numbers(c["bias"], "bias"),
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
        except ValueError as e:
            raise ValueError(f"corrupt detector file: {e}") from None


def _numbers(values, name):
    """A JSON array of numbers as a numeric array (QuantizedClassifier checks
    that they are whole); ValueError for a ragged or non-numeric one."""
    try:
        arr = np.array(values)
    except (ValueError, OverflowError):
        raise ValueError(f"{name} is not a regular array of numbers") from None
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"{name} is not an array of numbers")
    return arr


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


# the golden model's memory for one detection, at most: the estimate of check_memory
MODEL_BYTES = 3 << 30
# the largest frame side a core (and the model) takes (CoreParams max_width, max_height)
MAX_SIDE = 4096


def model_bytes(detector, shapes):
    """About the peak memory (bytes) of detecting on the model backend in
    frames of `shapes` (rows, cols): the resized frames, the largest frame's
    PFV volume and its patch codes and sums (model.binarize), its requests'
    likelihoods and the tiles and chunks of pooling (model.pool.POOL_BYTES,
    model.core.CHUNK)."""
    pixels = [int(r) * int(c) for r, c in shapes]
    if not pixels:
        return 0
    volume = max(pixels) * ((detector.num_fields + 7) // 8 + 16)
    windows = sum(p // (detector.step ** 2) + 1 for p in pixels) * 64
    return sum(pixels) + volume + windows + POOL_BYTES + CHUNK * 8 * 4 * detector.num_fields


def check_memory(detector, shapes, *, what="the image", image_scale=1.0, limit=MODEL_BYTES):
    """Refuse frames of `shapes` (a scale_plan's, made with `image_scale`)
    that a core cannot take (a side above MAX_SIDE) or whose detection on
    the model would need more than `limit` bytes (model_bytes), naming the
    image scale that would fit."""
    if not shapes:
        return
    rows, cols = max(shapes, key=lambda s: max(s))
    side, need = max(rows, cols), model_bytes(detector, shapes)
    if side <= MAX_SIDE and need <= limit:
        return
    reason = f"a side above {MAX_SIDE} pixels (a core's largest)" if side > MAX_SIDE else \
        f"about {need / 2 ** 30:.1f} GiB of memory (allowed {limit / 2 ** 30:.0f} GiB)"
    fit = image_scale * min(MAX_SIDE / side, np.sqrt(limit / need), 1.0)
    raise ValueError(f"{what} is too large: its largest detection frame would be {cols} x "
                     f"{rows}, {reason}; use --image-scale {np.floor(fit * 100) / 100:g} or less")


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


@dataclass
class DetectionStep:
    """What detection in one image asks of the core: the resized `frames`
    and, one per frame, their (N, 4) `requests` (detection_step), with the
    plan that maps the answers back to the image (detections_of)."""
    frames: list
    requests: list
    plan: _Plan
    mode: str


def detection_step(detector, image, *, image_scale=1.0, mode="frames"):
    """The core frames and requests of `detector` in a 2-D uint8 image."""
    image = np.asarray(image)
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"an image must be 2-D uint8 (grey), not {image.shape} "
                         f"{image.dtype}")
    plan = scale_plan(image.shape, detector, image_scale=image_scale, mode=mode)
    return DetectionStep([resize(image, fs) for fs in plan.frames], plan.requests, plan, mode)


def detections_of(detector, step, results, *, threshold=None, nms=True, column=0,
                  return_windows=False):
    """The Detections of a DetectionStep from the core's answers (a
    FrameResult per frame): margins from the likelihoods of the detector's
    two class rows at columns column, column + 1, kept from `threshold`
    (default: the detector's) up, overlaps suppressed (nms). With
    return_windows, also (margins, boxes, scales, FVs or None) of every window."""
    threshold = detector.threshold if threshold is None else threshold
    plan = step.plan
    if len(results) != len(step.frames):
        raise ValueError(f"{len(results)} results for the step's {len(step.frames)} frames")
    score = np.concatenate([
        margins(detector, r.likelihoods[:, column:column + 2],
                None if step.mode == "frames" else a)
        for r, a in zip(results, plan.areas)]) if results else np.zeros(0)
    errors = np.concatenate([r.errors for r in results]) if results else np.zeros(0, int)
    score[errors != 0] = -np.inf
    boxes = np.concatenate(plan.boxes) if plan.boxes else np.zeros((0, 4))
    scales = np.concatenate(plan.scales) if plan.scales else np.zeros(0)
    hits = np.flatnonzero((score >= threshold) & (errors == 0))
    order = hits[np.argsort(-score[hits], kind="stable")]
    if nms and len(order):
        order = order[non_maximum_suppression(boxes[order], score[order], detector.overlap)]
    found = Detections(np.round(boxes[order]).astype(np.int64), score[order], scales[order])
    if not return_windows:
        return found
    fvs = np.concatenate([r.fvs for r in results]) if results else None
    return found, (score, boxes, scales, fvs)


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
    out = []
    for image in images:
        step = detection_step(detector, image, image_scale=image_scale, mode=mode)
        results = core.process(step.frames, step.requests, want_fv=want_fv)
        found = detections_of(detector, step, results, threshold=threshold, nms=nms,
                              return_windows=return_windows)
        if return_windows and not want_fv:
            found = (found[0], found[1][:3] + (None,))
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
