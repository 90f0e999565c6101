# brfcore: every target bootstraps .venv (and the simulators' system packages) first.
VENV   ?= .venv
BIN    := $(VENV)/bin
READY  := $(VENV)/.installed
RUN    := PATH="$(abspath $(BIN)):$$PATH" $(BIN)
JOBS   ?= 2

.PHONY: help test test-full demo bench verilog clean

help:
	@echo "make demo       the main job on the embedded defaults (report in build/demo)"
	@echo "make test       the fast regression: model, HDL on Amaranth, Icarus and Verilator"
	@echo "make test-full  also the long full-frame runs"
	@echo "make bench      benchmarks, JSON in build/bench"
	@echo "make verilog    Verilog of the blocks in build/verilog"
	@echo "make clean      remove build/"

$(READY): pyproject.toml scripts/bootstrap.sh
	sh scripts/bootstrap.sh $(VENV)

test: $(READY)
	$(RUN)/pytest -n $(JOBS) -q

test-full: $(READY)
	$(RUN)/pytest -n $(JOBS) -q -m ""

demo: $(READY)
	$(RUN)/brfcore demo --out build/demo

bench: $(READY)
	mkdir -p build/bench
	$(RUN)/brfcore bench model --json > build/bench/model.json
	$(RUN)/brfcore bench exactness --json > build/bench/exactness.json
	$(RUN)/brfcore sim extract --simulator verilator --size 640x512 --json > build/bench/extract_verilator.json
	$(RUN)/brfcore resources extract --json > build/bench/resources_extract.json
	cat build/bench/*.json

verilog: $(READY)
	mkdir -p build/verilog
	$(RUN)/brfcore verilog distance -o build/verilog/brfcore_distance.v
	$(RUN)/brfcore verilog extract -o build/verilog/brfcore_extract.v

clean:
	rm -rf build
