"""What every command's argument hooks share: argument types, the dictionary
option, the benchmark parsers, the output of a command's document, warnings
on stderr and the signals that stop a long run cleanly (StopSignals).

The `brfcore` command (cli.py) is built from hooks: `brfcore.flows.cli` and
each application's `cli` module define `add_commands(subparsers)` and
`add_benches(benches)`; cli.py only loops over them.
"""

import argparse
import json
import math
import signal
import sys
import time

from .driver import BACKENDS
from .model import Dictionary, default_dictionary
from .sim import SIMULATORS

__all__ = ["BACKENDS", "SIMULATORS", "size", "positive", "at_least", "fraction",
           "dictionary", "load_dictionary", "warn", "emit", "add_bench", "add_sequences",
           "Progress", "StopSignals"]


def size(text):
    """WIDTHxHEIGHT as (width, height), both at least 1."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r} is not WIDTHxHEIGHT") from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"size {text!r}: allowed a width and a height >= 1")
    return w, h


def at_least(low):
    """An argument type: an integer >= `low`."""
    def integer(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{value} is out of range: allowed an integer "
                                             f">= {low}")
        return value
    integer.__name__ = f"integer >= {low}"
    return integer


def positive(text):
    """An argument type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} is out of range: allowed a number > 0")
    return value


def fraction(text):
    """An argument type: a probability 0 <= p < 1 (of a pause on a stream:
    1 would never let a transfer happen)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"{text} is out of range: allowed 0 <= p < 1")
    return value


def warn(text):
    """One warning line on stderr."""
    print(f"brfcore: warning: {text}", file=sys.stderr, flush=True)


def load_dictionary(path):
    """The dictionary file at `path`, its degenerate fields (all zero, all
    one, duplicates) told on stderr: they are legal but waste a field."""
    d = Dictionary.load(path)
    for problem in d.degenerate():
        warn(f"{path}: {problem}")
    return d


def dictionary(path, params):
    """The dictionary at `path` (default: the embedded one), checked against `params`."""
    return (load_dictionary(path) if path else default_dictionary()).check(params)


def emit(doc, as_json, text=None):
    """A command's result document: one JSON line, or `text(doc)` (default
    `key: value` lines)."""
    if as_json:
        print(json.dumps(doc))
    elif text is not None:
        print(text(doc))
    else:
        for key, value in doc.items():
            print(f"{key}: {value}")


def add_bench(benches, name, text, run, *, description=None, table=None):
    """A `brfcore bench NAME` parser whose `run(args)` returns the document,
    printed as JSON with --json, else as `table(doc)` or `key: value` lines."""
    b = benches.add_parser(name, help=text, description=description or text)
    b.add_argument("--json", action="store_true")
    b.set_defaults(run=lambda args: emit(run(args), args.json, table))
    return b


def add_sequences(b, default):
    """The options of a benchmark on folders of annotated sequences."""
    b.add_argument("--data", required=True, help="a folder of sequences in the "
                                                 "MILTrack layout (e.g. ../shared/data/tracking)")
    b.add_argument("--sequences", nargs="+", default=None,
                   help=f"the sequences under --data (default: {default})")
    b.add_argument("--backend", default="model", choices=BACKENDS,
                   help="the driver backend")


class Progress:
    """A plain progress line on stderr: `label`, frames done of all, the rate."""

    def __init__(self, label, total, stream=None):
        self.label, self.total, self.start = label, total, time.perf_counter()
        self.stream = sys.stderr if stream is None else stream     # the stderr of now

    def __call__(self, done):
        rate = done / max(1e-9, time.perf_counter() - self.start)
        width = 30
        filled = int(width * done / self.total) if self.total else width
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {done}/"
                          f"{self.total} frames, {rate:.1f} fps")
        if done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


class StopSignals:
    """SIGINT (Ctrl-C) and SIGTERM (kill) asked to stop a long run between two
    of its steps, so that its files are finished: inside `with StopSignals()
    as stop`, the first such signal sets `stop.signal` (a loop checks it
    after each step), a second one raises KeyboardInterrupt at once. The
    handlers are installed only in the main thread (elsewhere nothing changes)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signal, self._old = None, {}

    def _handle(self, signum, frame):
        if self.signal is not None:
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum)
        print(f"\nbrfcore: {self.signal.name}: stopping after this frame (again: at once)",
              file=sys.stderr, flush=True)

    def __enter__(self):
        try:
            self._old = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        except ValueError:                             # not the main thread
            self._old = {}
        return self

    def __exit__(self, *exc):
        for s, handler in self._old.items():
            signal.signal(s, handler)

    @property
    def exit_code(self):
        """128 + the signal's number (the shell's convention), 0 without one."""
        return 128 + int(self.signal) if self.signal is not None else 0
