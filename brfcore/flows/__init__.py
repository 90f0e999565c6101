"""The core's flows above the simulators and the driver: block simulations
against the model (simulate.py), Verilog and the Quartus project tree
(quartus.py), resource estimates (resources.py), the benchmarks of the model
and the hardware (bench.py), and their command-line hooks (cli.py)."""
