"""`brfcore demo` (`make demo`): a hook for brfcore.cli. The demo is imported
when it runs (a lazy import: it keeps `brfcore --help` fast)."""

from ...arguments import SIMULATORS

__all__ = ["add_commands", "add_benches"]


def cmd_demo(args):
    from .demo import run_demo
    return run_demo(args.out, simulator=args.simulator, core_simulator=args.core_simulator,
                    fpga=not args.no_fpga)


def add_commands(sub):
    p = sub.add_parser("demo", help="the end-to-end demo; writes a report")
    p.add_argument("--out", default="build/demo")
    p.add_argument("--simulator", choices=SIMULATORS, default="amaranth")
    p.add_argument("--core-simulator", choices=SIMULATORS + ("model",), default="verilator",
                   help="the simulator of the whole core's run")
    p.add_argument("--no-fpga", action="store_true", help="skip the Quartus tree")
    p.set_defaults(run=cmd_demo)


def add_benches(benches):
    """The demo has no benchmark."""
