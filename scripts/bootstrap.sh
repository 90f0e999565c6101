#!/bin/sh
# Make a ready environment from nothing: the system packages the simulators
# need (installed with apt when root, else named), then a virtual environment
# with brfcore and its pinned dependencies. Usage: bootstrap.sh VENV_DIR
set -eu
venv=${1:-.venv}
python=${PYTHON:-python3}

if ! command -v "$python" >/dev/null 2>&1; then
    echo "brfcore: no $python; install it with: apt-get install python3 python3-venv" >&2
    exit 1
fi
pyver=$("$python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')

missing=""
need() { command -v "$1" >/dev/null 2>&1 || missing="$missing $2"; }
need iverilog iverilog          # Icarus Verilog, for cocotb
need g++ g++                    # Verilator compiles its model with it
need make make
need perl perl                  # the verilator wrapper script
need cc gcc                     # the register map's C header is compiled by a test
need tclsh tcl                  # the SDC is evaluated by a test
# cocotb embeds Python: it needs the shared libpython of this version
has_libpython='import os, sys, sysconfig as s
name = s.get_config_var("INSTSONAME") or ""
sys.exit(".so" not in name or not os.path.exists(os.path.join(s.get_config_var("LIBDIR") or "", name)))'
if ! { ldconfig -p 2>/dev/null || /sbin/ldconfig -p 2>/dev/null; } | grep -q "libpython$pyver\.so" &&
   ! "$python" -c "$has_libpython" 2>/dev/null; then
    missing="$missing libpython$pyver"
fi
if [ ! -x "$venv/bin/python" ] && ! "$python" -c 'import ensurepip, venv' >/dev/null 2>&1; then
    missing="$missing python$pyver-venv"
fi

if [ -n "$missing" ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "brfcore: installing system packages:$missing"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing >/dev/null
    else
        echo "brfcore: missing system packages; install them with: sudo apt-get install$missing" >&2
        exit 1
    fi
fi

if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q --upgrade pip
"$venv/bin/python" -m pip install -q -e .
touch "$venv/.installed"
