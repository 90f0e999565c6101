"""The golden model of the whole core behind its interface: frames and
requests in, one FrameResult per frame out (docs/spec.md sections 5, 6, 10).

Every backend of brfcore.driver answers with these results, and the
simulation benches (sim.system) decode the hardware's into them, so that
one comparison (first_difference) serves them all.
"""

from dataclasses import dataclass

import numpy as np

from .classify import labels_of
from .extract import extract_pfv
from .store import group_results

__all__ = ["FrameResult", "model_results", "drop_unwanted", "first_difference"]


@dataclass(eq=False)
class FrameResult:
    """The answers to one frame's requests, in request order."""
    fvs: np.ndarray             # (N, 4K) int64; zero where want_fv is False or on an error
    likelihoods: np.ndarray     # (N, J) int64, J = rows of the loaded classifier
    labels: np.ndarray          # (N,) int64: the first largest likelihood's row
    errors: np.ndarray          # (N,) int64 RequestError codes (0: OK)

    def __len__(self):
        return len(self.errors)


def model_results(params, dictionary, classifier, frames, groups, wants, *, table=None):
    """[FrameResult] of the golden model. `table`: a prebuilt ActivationTable
    of `dictionary` (else extract_pfv builds one per frame)."""
    volumes = [extract_pfv(frame, dictionary, params, table=table) for frame in frames]
    results = [_frame_result(classifier, fvs, codes)
               for fvs, codes in group_results(volumes, groups, params)]
    return drop_unwanted(results, wants)


def _frame_result(classifier, fvs, codes):
    """A FrameResult, the likelihoods computed once for the labels too."""
    likelihoods = classifier.likelihoods(fvs)
    return FrameResult(fvs, likelihoods, labels_of(likelihoods), codes.astype(np.int64))


def drop_unwanted(results, wants):
    """The FVs not asked for set to 0, as a CPU that skips RESULT_FV would see them."""
    for result, want in zip(results, wants):
        result.fvs[~want] = 0
    return results


def first_difference(expected, got):
    """None, or (frame, request, what, expected, got) of the first difference
    between two lists of FrameResult."""
    if len(expected) != len(got):
        return (None, None, "frames", len(expected), len(got))
    for f, (a, b) in enumerate(zip(expected, got)):
        if len(a) != len(b):
            return (f, None, "requests", len(a), len(b))
        if len(a) == 0:
            continue
        for name in ("errors", "labels", "likelihoods", "fvs"):
            x, y = getattr(a, name), getattr(b, name)
            if x.shape != y.shape:
                return (f, None, f"{name} shape", x.shape, y.shape)
            rows = np.flatnonzero((x != y).reshape(len(a), -1).any(axis=1))
            if len(rows):
                n = int(rows[0])
                return (f, n, name, x[n].tolist(), y[n].tolist())
    return None
