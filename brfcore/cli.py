"""The `brfcore` command: learn, extract, simulate, emit Verilog, build the
Quartus tree, benchmark, detect, track, run the vision system, demo.

This module only assembles the parser: the core's own commands
(brfcore.flows.cli) and each application's (brfcore.apps.*.cli) declare
their arguments through two hooks, add_commands(subparsers) and
add_benches(benches).
"""

import argparse
import sys

from .apps.classify import cli as classify_cli
from .apps.demo import cli as demo_cli
from .apps.detect import cli as detect_cli
from .apps.system import cli as system_cli
from .apps.track import cli as track_cli
from .flows import cli as flows_cli

__all__ = ["HOOKS", "parser", "main"]

HOOKS = (flows_cli, classify_cli, detect_cli, track_cli, system_cli, demo_cli)


def parser():
    top = argparse.ArgumentParser(prog="brfcore", description=__doc__.split("\n\n")[0])
    sub = top.add_subparsers(dest="command", required=True)
    bench = sub.add_parser("bench", help="benchmarks, each a JSON object with --json")
    benches = bench.add_subparsers(dest="what", required=True, metavar="WHAT")
    for hooks in HOOKS:
        hooks.add_commands(sub)
        hooks.add_benches(benches)
    return top


def main(argv=None):
    args = parser().parse_args(argv)
    try:
        return args.run(args) or 0
    except (ValueError, TypeError, OSError) as e:
        print(f"brfcore: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
