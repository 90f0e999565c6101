"""What every command's argument hooks share: argument types, the dictionary
option, the benchmark parsers and the output of a command's document.

The `brfcore` command (cli.py) is built from hooks: `brfcore.flows.cli` and
each application's `cli` module define `add_commands(subparsers)` and
`add_benches(benches)`; cli.py only loops over them.
"""

import argparse
import json
import sys
import time

from .driver import BACKENDS
from .model import Dictionary, default_dictionary
from .sim import SIMULATORS

__all__ = ["BACKENDS", "SIMULATORS", "size", "dictionary", "emit", "add_bench",
           "add_sequences", "Progress"]


def size(text):
    """WIDTHxHEIGHT as (width, height)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r} is not WIDTHxHEIGHT") from None
    return w, h


def dictionary(path, params):
    """The dictionary at `path` (default: the embedded one), checked against `params`."""
    return (Dictionary.load(path) if path else default_dictionary()).check(params)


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
