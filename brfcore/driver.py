"""The host driver: one interface to the core, on the golden model or the simulated hardware.

    core = open_core("amaranth", params)          # or "model", "icarus", "verilator"
    core.load_dictionary(dictionary)
    core.load_classifier(quantized_classifier)
    results = core.process(frames, requests)      # [FrameResult], one per frame

Applications use only this interface, so they run unchanged on every backend.
The "model" backend computes with the golden model (extract_pfv,
model.store.group_results, the classifier). The hardware backends run
sim.system.SystemBench (hdl.core.Core) in one simulation per process() call,
from reset: the dictionary and class matrix loaded through the register
interface (brfcore.programs), CONTROL.ENABLE, the frames as Avalon-ST Video,
the requests through the request sink, the results decoded from the result
source (hdl.core.core_result_layout), and the status registers read back.

What users never see: request groups (docs/spec.md section 10). A frame with
no request is sent one hidden 1x1 request at its bottom-right pixel, and the
last frame's group ends with one, so that every frame is counted before the
status is read; their results are dropped. A corner that the request fields
cannot carry (negative, or beyond 2^row_bits / 2^col_bits) is out of frame:
the driver answers it itself, as the core would (FV 0, the biases), and does
not send it (it is not in REQUEST_ERROR_COUNT).
"""

from dataclasses import dataclass, field

import numpy as np

from .model import Dictionary, QuantizedClassifier, extract_pfv
from .model.binarize import check_frame
from .model.classify import labels_of
from .model.pool import RequestError, check_requests, fits_request_fields
from .model.store import group_results
from .params import CoreParams

__all__ = ["BACKENDS", "open_core", "FrameResult", "RunStats", "HardwareMismatch",
           "CoreDriver", "ModelCore", "SimulatedCore", "HardwareRun", "first_difference",
           "model_results"]

BACKENDS = ("model", "amaranth", "icarus", "verilator")

STATUS_REGISTERS = ("STATUS", "ERROR_FLAGS", "FRAME_COUNT", "VIDEO_ERROR_COUNT",
                    "REQUEST_ERROR_COUNT", "OVERFLOW_COUNT", "VIDEO_OVERFLOW_COUNT",
                    "VIDEO_MISMATCH_COUNT")


@dataclass(eq=False)
class FrameResult:
    """The answers to one frame's requests, in request order."""
    fvs: np.ndarray             # (N, 4K) int64; zero where want_fv is False or on an error
    likelihoods: np.ndarray     # (N, J) int64, J = rows of the loaded classifier
    labels: np.ndarray          # (N,) int64: the first largest likelihood's row
    errors: np.ndarray          # (N,) int64 RequestError codes (0: OK)

    def __len__(self):
        return len(self.errors)


@dataclass
class RunStats:
    """What a hardware run took and what its status registers said."""
    cycles: int                 # from reset to the last result
    frames: int
    cycles_per_frame: float
    requests_sent: int          # through the request sink, the hidden ones included
    host_answered: int          # requests the fields cannot carry, answered by the driver
    avalon_violations: int      # Avalon-MM rule breaches the memory model counted
    stream_violations: list     # stream rule breaches on the bench's outputs
    status: dict = field(default_factory=dict)    # {register: {field: value}}


class HardwareMismatch(AssertionError):
    """The simulated core answered differently from the golden model."""


def open_core(backend="model", params=CoreParams(), *, memory_timing=None, seed=0, idle=0.0,
              backpressure=0.0, check=False, waves=None):
    """A core driver on `backend` (one of BACKENDS).

    Hardware backends only: `memory_timing` (sim.memory_model.MemoryTiming),
    `seed`, `idle` (chance of an idle cycle before each video beat, request or
    register access), `backpressure` (chance the result sink is not ready),
    `check` (compare every run with the model, raise HardwareMismatch on the
    first differing request or status counter), `waves` (a trace file path).
    """
    if not isinstance(params, CoreParams):
        raise TypeError(f"params must be a CoreParams, not {type(params).__name__}")
    if backend == "model":
        return ModelCore(params)
    if backend in BACKENDS:
        return SimulatedCore(params, backend, memory_timing=memory_timing, seed=seed,
                             idle=idle, backpressure=backpressure, check=check, waves=waves)
    raise ValueError(f"backend {backend!r} is not supported: allowed {', '.join(BACKENDS)}")


class CoreDriver:
    """The interface every backend shares: loads, input checks, want_fv."""

    def __init__(self, params):
        self.params = params
        self.dictionary = self.classifier = self.stats = None

    def load_dictionary(self, dictionary):
        if not isinstance(dictionary, Dictionary):
            raise TypeError(f"dictionary must be a Dictionary, not {type(dictionary).__name__}")
        self.dictionary = dictionary.check(self.params)

    def load_classifier(self, classifier):
        if not isinstance(classifier, QuantizedClassifier):
            raise TypeError(f"classifier must be a QuantizedClassifier, not "
                            f"{type(classifier).__name__}")
        try:
            classifier.check(self.params)
        except ValueError as e:
            raise ValueError(f"the classifier does not fit the core (J <= "
                             f"{self.params.num_classes}, G = 4K = {self.params.feature_len}): "
                             f"{e}") from None
        self.classifier = classifier

    def process(self, frames, requests, want_fv=None):
        """[FrameResult] of each frame's requests.

        `frames`: a list of 2-D integer images, W x W up to max_height x
        max_width; `requests`: a list, one per frame, of (N, 4) integer arrays
        of inclusive corners (r0, c0, r1, c1); `want_fv`: None (every FV), a
        bool, or a list, one per frame, of N bools.
        """
        if self.dictionary is None or self.classifier is None:
            raise RuntimeError("load_dictionary() and load_classifier() before process()")
        frames = [self._check_frame(n, f) for n, f in enumerate(_as_list(frames, "frames"))]
        groups = [_check_requests(n, r) for n, r in enumerate(_as_list(requests, "requests"))]
        if len(groups) != len(frames):
            raise ValueError(f"{len(groups)} request arrays for {len(frames)} frames: "
                             f"allowed one per frame (an empty one for no request)")
        if not frames:
            return []
        return self._run(frames, groups, _check_wants(want_fv, groups))

    def _check_frame(self, n, frame):
        p = self.params
        frame = np.asarray(frame)
        allowed = (np.uint8,) if p.pixel_bits <= 8 else (np.uint8, np.uint16)
        if frame.dtype not in allowed:
            raise TypeError(f"frame {n} is {frame.dtype}: allowed "
                            f"{', '.join(np.dtype(d).name for d in allowed)}")
        try:
            check_frame(frame, p)
        except ValueError as e:
            raise ValueError(f"frame {n}: {e}") from None
        if frame.shape[0] > p.max_height or frame.shape[1] > p.max_width:
            raise ValueError(f"frame {n} of {frame.shape[0]} x {frame.shape[1]} (rows x "
                             f"columns) is too large: allowed up to {p.max_height} x "
                             f"{p.max_width} (max_height x max_width)")
        return frame

    def _run(self, frames, groups, wants):
        raise NotImplementedError


def _as_list(values, name):
    if isinstance(values, np.ndarray) or not isinstance(values, (list, tuple)):
        raise TypeError(f"{name} must be a list (one entry per frame), not "
                        f"{type(values).__name__}")
    return list(values)


def _check_requests(n, rects):
    rects = np.asarray(rects)
    if rects.size == 0:
        return np.zeros((0, 4), np.int64)
    if rects.dtype == bool or not np.issubdtype(rects.dtype, np.integer):
        raise TypeError(f"requests of frame {n} must be integers, not {rects.dtype}")
    if rects.ndim != 2 or rects.shape[1] != 4:
        raise ValueError(f"requests of frame {n} must be (N, 4) corners (r0, c0, r1, c1), "
                         f"not of shape {rects.shape}")
    return rects.astype(np.int64)


def _check_wants(want_fv, groups):
    if want_fv is None or isinstance(want_fv, (bool, np.bool_)):
        return [np.full(len(g), want_fv is None or bool(want_fv)) for g in groups]
    wants = _as_list(want_fv, "want_fv")
    if len(wants) != len(groups):
        raise ValueError(f"{len(wants)} want_fv arrays for {len(groups)} frames")
    out = []
    for n, (want, rects) in enumerate(zip(wants, groups)):
        want = np.asarray(want, bool).reshape(-1)
        if len(want) != len(rects):
            raise ValueError(f"want_fv of frame {n} has {len(want)} entries for "
                             f"{len(rects)} requests")
        out.append(want)
    return out


def model_results(params, dictionary, classifier, frames, groups, wants, *, table=None):
    """[FrameResult] of the golden model. `table`: a prebuilt ActivationTable
    of `dictionary` (else extract_pfv builds one per frame)."""
    volumes = [extract_pfv(frame, dictionary, params, table=table) for frame in frames]
    results = [_frame_result(classifier, fvs, codes)
               for fvs, codes in group_results(volumes, groups, params)]
    return _drop_unwanted(results, wants)


def _frame_result(classifier, fvs, codes):
    """A FrameResult, the likelihoods computed once for the labels too."""
    likelihoods = classifier.likelihoods(fvs)
    return FrameResult(fvs, likelihoods, labels_of(likelihoods), codes.astype(np.int64))


def _drop_unwanted(results, wants):
    """The FVs not asked for set to 0, as a CPU that skips RESULT_FV would see them."""
    for result, want in zip(results, wants):
        result.fvs[~want] = 0
    return results


class ModelCore(CoreDriver):
    """The golden model behind the driver interface. The dictionary's
    activation table (the PFV of every patch code) is built once per loaded
    dictionary, not per process() call."""

    _table = None

    def load_dictionary(self, dictionary):
        super().load_dictionary(dictionary)
        self._table = None                       # built on the next process()

    def _run(self, frames, groups, wants):
        return model_results(self.params, self.dictionary, self.classifier, frames, groups,
                             wants, table=self._activation_table())

    def _activation_table(self):
        from .model.extract import ActivationTable
        if not ActivationTable.fits(self.params):
            return None                          # extract_pfv takes the packed path
        if self._table is None:
            self._table = ActivationTable(self.dictionary, self.params)
        return self._table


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


class SimulatedCore(CoreDriver):
    """The core in Amaranth's simulator, or its Verilog on Icarus or Verilator."""

    def __init__(self, params, simulator, *, memory_timing, seed, idle, backpressure, check,
                 waves):
        if params.pixel_bits < 4:
            raise ValueError(f"pixel_bits = {params.pixel_bits} is out of range for the "
                             f"core: allowed 4..16 (the Avalon-ST Video type nibble)")
        super().__init__(params)
        from .sim.memory_model import MemoryTiming
        self.simulator, self.check, self.waves = simulator, check, waves
        self.memory_timing = MemoryTiming() if memory_timing is None else memory_timing
        self.seed, self.idle, self.backpressure = seed, idle, backpressure
        self.run = None             # the last run's HardwareRun

    def _run(self, frames, groups, wants):
        from .sim.cases import run_case
        from .sim.system import SystemBench
        run = HardwareRun(self.params, self.dictionary, self.classifier, frames, groups,
                           wants, idle=self.idle, backpressure=self.backpressure,
                           seed=self.seed)
        bench = SystemBench(self.params, timing=self.memory_timing)
        outcome = run_case(run.case, bench, self.simulator, waves=self.waves)
        results, self.stats = run.decode(outcome)
        self.run = run
        _drop_unwanted(results, wants)
        if self.check:
            self.compare(model_results(self.params, self.dictionary, self.classifier, frames,
                                       groups, wants), results)
        return results

    def compare(self, expected, results):
        """Raise HardwareMismatch at the first request, status counter or
        protocol rule where the last run (`results`, self.stats) is not `expected`."""
        run = self.run
        diff = first_difference(expected, results)
        if diff is not None:
            f, n, what, want, got = diff
            where = "the run" if f is None else f"frame {f}" if n is None else \
                f"frame {f} request {n} {run.frames[f].rects[n].tolist()}"
            raise HardwareMismatch(f"{self.simulator}: {where}: {what} differ: model {want}, "
                                   f"hardware {got}")
        for name, want in run.expected_status(expected).items():
            got = self.stats.status[name]["VALUE"]
            if got != want:
                raise HardwareMismatch(f"{self.simulator}: {name} = {got}, the model "
                                       f"says {want}")
        if self.stats.avalon_violations or self.stats.stream_violations:
            raise HardwareMismatch(f"{self.simulator}: protocol violations: Avalon-MM "
                                   f"{self.stats.avalon_violations}, streams "
                                   f"{self.stats.stream_violations}")


@dataclass
class _FramePlan:
    shape: tuple
    rects: np.ndarray           # (N, 4) the user's requests
    want: np.ndarray            # (N,) bool
    sent: np.ndarray            # indices of the requests sent to the core, in order
    hidden: int                 # hidden 1x1 requests after them (0 or 1)


class HardwareRun:
    """One simulation of the whole core: the stimulus (`case`) and `decode`,
    which turns the bench's outputs into [FrameResult] and RunStats."""

    def __init__(self, params, dictionary, classifier, frames, groups, wants, *, idle=0.0,
                 backpressure=0.0, seed=0):
        from .programs import classifier_program, dictionary_program
        from .registers import RegisterMap
        from .sim.cases import Case
        from .sim.engine import BenchConfig
        from .sim.system import csr_layout, video_beats
        self.params, self.classifier = params, classifier
        self.rmap, self._access = RegisterMap(params), csr_layout(params)
        self.frames = []
        for n, (frame, rects, want) in enumerate(zip(frames, groups, wants)):
            sent = np.flatnonzero(fits_request_fields(rects, params))
            last = n == len(frames) - 1
            self.frames.append(_FramePlan(frame.shape, rects, want, sent,
                                          int(last or len(sent) == 0)))

        setup = dictionary_program(params, dictionary) + classifier_program(params, classifier)
        setup += [(self.rmap.offset("CONTROL"), self.rmap.encode("CONTROL", ENABLE=1))]
        inputs = [self._write(a, w) for a, w in setup] + [self._read("ID_MAGIC")]
        start = 2 * len(setup) + 100                    # video and requests after the loads
        for frame in frames:
            inputs += [("video", w, start) for w in video_beats(params, frame)]
        self.requests = self._requests()
        inputs += [("requests", word, start) for word, _, _ in self.requests]
        inputs += [self._read(name, "results") for name in STATUS_REGISTERS]
        p = params
        budget = 4 * len(inputs) + len(self.requests) * (p.num_classes * p.feature_len + 6000) \
            + sum(20 * f.size + 2000 for f in frames)
        config = BenchConfig(inputs=inputs, outputs={"results": len(self.requests),
                                                     "csr_data": 1 + len(STATUS_REGISTERS)},
                             idle=idle, backpressure=backpressure, seed=seed, lanes=True,
                             max_cycles=budget, drain_cycles=64, probes=["violations"])
        self.case = Case(config, {})

    def _write(self, address, word):
        return ("csr", self._access.const({"address": address // 4, "data": word, "write": 1})
                .as_value().value)

    def _read(self, name, after=None):
        item = ("csr", self._access.const({"address": self.rmap.offset(name) // 4})
                .as_value().value)
        return item + ((f"after:{after}",) if after else ())

    def _requests(self):
        """[(request word, tag, want_fv)] in the order the core takes them."""
        from .hdl.core import core_request_layout
        layout, out = core_request_layout(self.params), []
        for plan in self.frames:
            h, x = plan.shape
            items = [(plan.rects[k], bool(plan.want[k])) for k in plan.sent]
            items += [((h - 1, x - 1, h - 1, x - 1), False)] * plan.hidden
            for k, (rect, want) in enumerate(items):
                tag = len(out) & 0xFFFF
                out.append((layout.const({
                    "r0": int(rect[0]), "c0": int(rect[1]), "r1": int(rect[2]),
                    "c1": int(rect[3]), "tag": {"tag": {"want_fv": int(want), "tag": tag},
                                                "last": int(k == len(items) - 1)}})
                    .as_value().value, tag, want))
        return out

    def decode(self, outcome):
        """([FrameResult], RunStats) of a BenchResult."""
        from amaranth.lib import data
        from .hdl.core import core_result_layout
        from .registers import MAGIC
        p, rows = self.params, len(self.classifier.bias)
        answers = outcome.outputs["csr_data"]
        if answers[0] != MAGIC:
            raise RuntimeError(f"ID_MAGIC reads {answers[0]:#x}, not {MAGIC:#x}: "
                               f"the register interface does not answer")
        layout, words = core_result_layout(p), iter(outcome.outputs["results"])
        results, seq = [], 0
        for f, plan in enumerate(self.frames):
            result = self._host_answers(plan)
            items = list(plan.sent) + [None] * plan.hidden
            for k, n in enumerate(items):
                value = data.Const(layout, next(words))
                _, tag, want = self.requests[seq]
                got = (value.tag.tag, value.tag.last, value.want_fv)
                if got != (tag, int(k == len(items) - 1), int(want)):
                    raise HardwareMismatch(f"result {seq} (frame {f}) carries tag, last, "
                                           f"want_fv = {got}, expected "
                                           f"{(tag, int(k == len(items) - 1), int(want))}")
                seq += 1
                if n is None:
                    continue
                result.errors[n] = value.tag.error
                result.labels[n] = value.label
                result.likelihoods[n] = [value.likelihoods[j] for j in range(rows)]
                result.fvs[n] = [value.fv[g] for g in range(p.feature_len)]
            results.append(result)
        status = {name: self.rmap.decode(name, word)
                  for name, word in zip(STATUS_REGISTERS, answers[1:])}
        stats = RunStats(cycles=outcome.cycles, frames=len(self.frames),
                         cycles_per_frame=outcome.cycles / max(1, len(self.frames)),
                         requests_sent=len(self.requests),
                         host_answered=sum(len(f.rects) - len(f.sent) for f in self.frames),
                         avalon_violations=outcome.probes.get("violations"),
                         stream_violations=list(outcome.violations), status=status)
        return results, stats

    def _host_answers(self, plan):
        """A FrameResult with the requests the core is not sent answered as it
        would (out of frame: FV 0, the biases); the others to be filled in."""
        n, p = len(plan.rects), self.params
        fvs = np.zeros((n, p.feature_len), np.int64)
        errors = check_requests(plan.rects, plan.shape, p).astype(np.int64)
        return FrameResult(fvs, self.classifier.likelihoods(fvs), self.classifier.labels(fvs),
                           errors)

    def expected_status(self, expected):
        """{register: VALUE} the status counters should read after the run."""
        errors = sum(int((r.errors[plan.sent] != RequestError.OK).sum())
                     for r, plan in zip(expected, self.frames))
        return {"FRAME_COUNT": len(self.frames) & 0xFFFF, "VIDEO_ERROR_COUNT": 0,
                "REQUEST_ERROR_COUNT": errors, "OVERFLOW_COUNT": 0}
