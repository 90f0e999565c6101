# Timing constraints of brfcore_core, the whole core (brfcore.flows.quartus.sdc_text).
#
# Two clocks with no phase relation; set PIXEL_CLOCK_MHZ or CORE_CLOCK_MHZ
# before this file is read to change them.
#  pixel_clk  the video input (Avalon-ST sink): 20 MHz, the paper's pixel
#             clock for 640 x 512 at 50 Hz (16.4 Mpixel/s and the blanking).
#  clk        everything else: 300 MHz, the paper's fastest clock (15 x the
#             pixel clock, summation and classification).
# The clocks meet only in the video input: an AsyncFIFO (Gray-coded pointers)
# and toggle handshakes, each through a synchronizer. No path is timed
# between the two groups.
if {![info exists PIXEL_CLOCK_MHZ]} { set PIXEL_CLOCK_MHZ 20 }
if {![info exists CORE_CLOCK_MHZ]} { set CORE_CLOCK_MHZ 300 }
create_clock -name pixel_clk -period [expr {1000.0 / $PIXEL_CLOCK_MHZ}] [get_ports {pixel_clk}]
create_clock -name clk -period [expr {1000.0 / $CORE_CLOCK_MHZ}] [get_ports {clk}]
derive_clock_uncertainty
set_clock_groups -asynchronous -group [get_clocks {pixel_clk}] -group [get_clocks {clk}]
