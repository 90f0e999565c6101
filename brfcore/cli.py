"""The `brfcore` command: learn, extract, simulate, emit Verilog, build the
Quartus tree, benchmark, detect, track, run the vision system, demo.

This module only assembles the parser: the core's own commands
(brfcore.flows.cli) and each application's (brfcore.apps.*.cli) declare
their arguments through two hooks, add_commands(subparsers) and
add_benches(benches).
"""

import argparse
import re
import sys

from .apps.classify import cli as classify_cli
from .apps.demo import cli as demo_cli
from .apps.detect import cli as detect_cli
from .apps.system import cli as system_cli
from .apps.track import cli as track_cli
from .flows import cli as flows_cli

__all__ = ["HOOKS", "Parser", "parser", "main"]

HOOKS = (flows_cli, classify_cli, detect_cli, track_cli, system_cli, demo_cli)


class Parser(argparse.ArgumentParser):
    """argparse's parser with its errors in one line, as the commands' own
    (`PROG: error: ...`, exit code 2), the usage left to --help."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def parser():
    top = Parser(prog="brfcore", description=__doc__.split("\n\n")[0])
    sub = top.add_subparsers(dest="command", required=True)
    bench = sub.add_parser("bench", help="benchmarks, each a JSON object with --json")
    benches = bench.add_subparsers(dest="what", required=True, metavar="WHAT")
    for hooks in HOOKS:
        hooks.add_commands(sub)
        hooks.add_benches(benches)
    return top


# a value that starts with a minus sign and holds a comma (--box -10,-10,40,40):
# argparse would take it for an option
_NEGATIVE_LIST = re.compile(r"^-\d*\.?\d+(e[-+]?\d+)?(,[-+]?(\d*\.?\d+(e[-+]?\d+)?)?)+$", re.I)


def _negative_lists(argv):
    """argv with `--option -1,2,...` joined as `--option=-1,2,...`."""
    out = []
    for token in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and \
                _NEGATIVE_LIST.match(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser().parse_args(_negative_lists(argv))
    try:
        return args.run(args) or 0
    except (ValueError, TypeError, OSError) as e:
        print(f"brfcore: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
