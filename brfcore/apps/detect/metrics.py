"""Scoring detections by the paper's conservative criterion (supplementary
section 1): a detection is correct if its centre falls inside a true object;
an object is found if its centre falls inside a detection."""

import numpy as np

__all__ = ["centre_hits", "precision_recall", "average_precision"]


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
