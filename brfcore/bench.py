"""Benchmarks of the golden model, each beside a peer measured in the same run."""

import time

import numpy as np

from .params import CoreParams


def _median_ms(fn, repeat):
    fn()                                                   # warm caches
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def bench_model(args):
    """PFV volume of a real 640x512 frame vs scikit-image's LBP (P=8, R=1)."""
    from skimage.feature import local_binary_pattern
    from .model import ActivationTable, default_dictionary, extract_pfv, extract_pfv_packed
    from .model.images import benchmark_frame
    params = CoreParams()
    dictionary = default_dictionary()
    frame = benchmark_frame(params.max_height, params.max_width)
    start = time.perf_counter()
    table = ActivationTable(dictionary, params)
    table_ms = 1e3 * (time.perf_counter() - start)
    pfv_ms = _median_ms(lambda: extract_pfv(frame, dictionary, params, table=table), args.repeat)
    packed_ms = _median_ms(lambda: extract_pfv_packed(frame, dictionary, params),
                           max(3, args.repeat // 5))
    lbp_ms = _median_ms(lambda: local_binary_pattern(frame, 8, 1), args.repeat)
    return {"frame": f"{frame.shape[1]}x{frame.shape[0]}", "K": params.num_fields,
            "W": params.patch_size, "repeat": args.repeat,
            "pfv_ms": round(pfv_ms, 3), "lbp_ms": round(lbp_ms, 3),
            "ratio": round(pfv_ms / lbp_ms, 4),
            "packed_ms": round(packed_ms, 3), "packed_ratio": round(packed_ms / lbp_ms, 4),
            "table_build_ms": round(table_ms, 3)}


EXACTNESS_SPARSITY = ((0.0, 4), (0.25, 4), (0.5, 4), (0.75, 4), (1.0, 4), (1.5, 4),
                      (-0.5, 4), (-1.25, 4))


def bench_exactness(args):
    """Integer PFV vs the real-valued rule, exact and float64, on bundled images."""
    from .model import default_dictionary
    from .model.exactness import disagreement
    from .model.images import training_images
    frames, dictionary = training_images(), default_dictionary()
    rows = {}
    for m, f in EXACTNESS_SPARSITY:
        report = disagreement(frames, dictionary, CoreParams(sparsity=m, sparsity_frac_bits=f))
        rows[str(m)] = {k: v for k, v in report.items() if k.endswith("_per_million")}
    return {"images": len(frames), "patches": report["patches"],
            "bits": report["bits"], "by_sparsity": rows}
