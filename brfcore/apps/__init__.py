"""The applications of the core, one package each: its logic, its
command-line hooks (`cli.py`: add_commands, add_benches) and its benchmark.
They reach the core only through brfcore.driver, so they run unchanged on
every backend."""
