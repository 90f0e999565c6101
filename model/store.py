"""What the PFV store answers: requests in groups, one group per frame (hdl.band_pooler).

Frame f is what its PFV stream wrote: all its rows, or, for a malformed frame,
the rows complete before its error item. Group f of requests is answered from
frame f: the FV of each good rectangle, FV = 0 and the error code of
check_requests for the others (against the frame as written).
"""

import numpy as np

from .pool import check_requests, pool_features

__all__ = ["group_results"]


def group_results(frames, groups, params):
    """[(fvs (N, 4K) int64, codes (N,))] of each group, over frames[f] (H_f, X, bytes)."""
    if len(groups) > len(frames):
        raise ValueError(f"{len(groups)} request groups for {len(frames)} frames: "
                         f"allowed one group per frame")
    results = []
    for volume, rects in zip(frames, groups):
        rects = np.asarray(rects, np.int64).reshape(-1, 4)
        codes = check_requests(rects, volume.shape[:2], params)
        fvs = np.zeros((len(rects), params.feature_len), np.int64)
        good = codes == 0
        if good.any():
            fvs[good] = pool_features(volume, rects[good], params)
        results.append((fvs, codes))
    return results
