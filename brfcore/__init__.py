"""brfcore: a binary receptive-field vision core for FPGAs, its golden model and its test benches."""

from .params import CoreParams

__version__ = "0.1.0"
__all__ = ["CoreParams", "__version__"]
