"""`brfcore bench classify` (the paper's Fig. 5 and Fig. 6): a hook for brfcore.cli."""

from ...arguments import add_bench
from . import bench

__all__ = ["add_commands", "add_benches"]


def add_commands(sub):
    """Classification has no command of its own: its work is the benchmark."""


def add_benches(benches):
    bench.add_arguments(add_bench(benches, "classify", "Fig. 5 and Fig. 6: CIFAR-10, KTH-TIPS, "
                                  "LBP", bench.run_from_args,
                                  description=bench.__doc__.split("\n\n")[0],
                                  table=bench.format_table))
