"""`make demo`: the core's main job on the embedded defaults (see demo.py)."""

from .demo import run_demo

__all__ = ["run_demo"]
