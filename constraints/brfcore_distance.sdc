# Timing constraints for the binarize + distance block (brfcore_distance,
# `make verilog`) synthesized on its own. The whole core's constraints, with
# its pixel and core clocks, come with the core's top level.
#
# One clock, `clk`, at CORE_CLOCK_MHZ (set it before sourcing this file). The
# block takes one patch per cycle, so for 640 x 512 at 50 Hz it needs at least
# the paper's 20 MHz pixel clock; 100 MHz is the paper's distance clock.
if {![info exists CORE_CLOCK_MHZ]} { set CORE_CLOCK_MHZ 100.0 }
create_clock -name clk -period [expr {1000.0 / $CORE_CLOCK_MHZ}] [get_ports clk]
derive_clock_uncertainty
# Reset is synchronous and held for several cycles.
set_false_path -from [get_ports rst]
