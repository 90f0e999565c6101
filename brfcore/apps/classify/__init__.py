"""Image classification with the core's features: the paper's Fig. 5 (Real,
Binary 1, Binary 2 on CIFAR-10) and Fig. 6 (binary fields against LBP), in
bench.py; `brfcore bench classify` (cli.py)."""
