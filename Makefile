# manduca - every entry point. `make help` lists them.
#
# Each part keeps its own rules in <part>/rules.mk; this file holds what they
# share: the Python venv, system packages, and the aggregate targets.

SHELL := /bin/bash
.DEFAULT_GOAL := help
.SUFFIXES:

ROOT   := $(abspath .)
BUILD  := $(ROOT)/build
VENV   := $(ROOT)/.venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
SYSPY  ?= python3
STAMP  := $(VENV)/.installed

HOST_CC     ?= cc
HOST_CFLAGS := -std=c11 -Wall -Wextra -Werror -O2 -g -fPIC
ARM_CC      := arm-none-eabi-gcc

# Aggregates the part rules append to.
TEST_C_TARGETS :=
BENCH_PREREQS  :=

.PHONY: help venv sys-deps test test-c test-py test-stress lint demo bench proto firmware flash sim \
        host-native qemu-smoke fuzz clean

help:
	@echo "manduca - make targets"
	@echo "  make demo        learn, optimise and run gaits on the emulator; writes runs/demo-*/"
	@echo "  make test        every test, Python and C (installs what it needs)"
	@echo "                   pytest runs on every core (up to 4); PYTEST_JOBS=0 for one process"
	@echo "  make test-stress make test 3 times in a row with every core kept busy (STRESS_RUNS=3)"
	@echo "  make firmware    cross-build the STM32F411 image and check the size budget"
	@echo "  make flash       flash the Nucleo-F411RE (PROBE=openocd|st-flash)"
	@echo "  make sim         build the emulator's shared library"
	@echo "  make host-native build the host's C gait search (make venv, test, demo, bench do it)"
	@echo "  make qemu-smoke  boot the ARM image in QEMU and talk to it"
	@echo "  make fuzz        libFuzzer on the C frame decoder (FUZZ_SECONDS=60)"
	@echo "  make bench       speed and size figures next to what they compare with"
	@echo "  make proto       regenerate the C protocol code from protocol/schema.toml"
	@echo "  make lint        ruff"

# ------------------------------------------------------------------ Python venv

$(STAMP): pyproject.toml
	@test -x $(PY) || $(SYSPY) -m venv $(VENV)
	$(PIP) install -q --upgrade pip >/dev/null
	$(PIP) install -q -e '.[dev]'
	@touch $@

venv: $(STAMP) host-native

# ------------------------------------------------------------------ system packages
# Installed with apt-get when missing and permitted (root or passwordless sudo,
# and MANDUCA_NO_APT unset) by tests/tools/sys_deps.sh; "a|b" = a, else b.
# Tests that need a missing one skip loudly; with MANDUCA_REQUIRE_TOOLS=1 (.ci/run)
# a missing package or tool is an error naming it. The stamp means "all installed".

SYS_PACKAGES := gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm clang \
                libclang-rt-dev|libclang-rt-14-dev valgrind stress-ng
SYS_STAMP    := $(BUILD)/.sys-deps

$(SYS_STAMP): $(ROOT)/tests/tools/sys_deps.sh $(ROOT)/Makefile
	@$(SHELL) $< $@ $(BUILD)/apt.log $(foreach p,$(SYS_PACKAGES),'$(p)')

sys-deps: $(SYS_STAMP)

# ------------------------------------------------------------------ parts

include protocol/rules.mk
include firmware/rules.mk
include hil_sim/rules.mk
include host/rules.mk

# ------------------------------------------------------------------ aggregates

# C suites first (all of them, -k), then Python; fails if either failed.
test: $(STAMP) $(SYS_STAMP)
	@rc=0; \
	$(MAKE) --no-print-directory -k test-c || rc=1; \
	$(MAKE) --no-print-directory test-py || rc=1; \
	if [ $$rc -ne 0 ]; then echo "make test: FAILED (see above)"; fi; exit $$rc

test-c: $(TEST_C_TARGETS)

# pytest workers (pytest-xdist): one per core, at most 4; PYTEST_JOBS=0 runs in one process
PYTEST_JOBS ?= auto
test-py: $(STAMP) sim host-native
	@rc=0; $(VENV)/bin/ruff check . || rc=1; \
	$(VENV)/bin/pytest -q -n $(PYTEST_JOBS) --maxprocesses=4 --dist worksteal $(PYTEST_ARGS) || rc=1; \
	exit $$rc

# `make test` STRESS_RUNS times under a CPU hog on every core (tests/tools/stress.sh); its
# result goes to build/test-stress/result.json, which `make bench` reports. A subset:
# make test-stress STRESS_RUNS=1 STRESS_TARGET=test-py PYTEST_ARGS=tests/host/test_clock.py
STRESS_RUNS   ?= 3
STRESS_TARGET ?= test
test-stress: $(STAMP) $(SYS_STAMP)
	@$(SHELL) tests/tools/stress.sh $(BUILD)/test-stress $(STRESS_RUNS) $(STRESS_TARGET) \
	  $(if $(PYTEST_ARGS),PYTEST_ARGS='$(PYTEST_ARGS)')

lint: $(STAMP)
	$(VENV)/bin/ruff check .

demo: $(STAMP) sim host-native
	$(VENV)/bin/manduca demo

# the bench extra (anchors measured in the same run: pymavlink)
BENCH_STAMP := $(VENV)/.bench-installed
$(BENCH_STAMP): pyproject.toml $(STAMP)
	$(PIP) install -q -e '.[dev,bench]'
	@touch $@

bench: $(STAMP) $(BENCH_STAMP) $(SYS_STAMP) sim host-native $(BENCH_PREREQS)
	$(PY) -m tests.bench

clean:
	rm -rf $(BUILD)
