# The trigger chain's build, bench and tests.
#
#   make flash-sim   set up what is missing, build, start the simulated bench
#                    (live, paced to the wall clock and bridged to vcan0, where vcan0 exists;
#                    GDB=rim_fl: that chip waits for avr-gdb, docs/debugging.md)
#   make test        the whole suite (starts its own benches)
#   make flash-hw BOARD=gateway|transmitter|rim   program a real board with avrdude (docs/hil.md)
#
# `make firmware DBC=path` builds the gateway from another CAN database.
# Other targets: deps, firmware, simbench (the bench binary), stop-sim, sim-status,
# bench (the figures of docs/performance.md, also `make benchmark`; benchmark-quick:
# its smoke test), profile (callgrind: where the bench's instructions go),
# vcan, guest, test-live, fuzz (SECONDS=N per target, docs/fuzzing.md), coverage (the suite's
# firmware line coverage as lcov and HTML in build/coverage, docs/coverage.md), clean, distclean.
# Everything a fresh Debian/Ubuntu machine needs is installed by `make deps`
# (apt packages, then a virtualenv .venv with pyproject.toml's dependencies);
# it is idempotent and quick once satisfied.

SHELL        := /bin/bash
.DEFAULT_GOAL := all

ROOT         := $(abspath .)
BUILD        := $(ROOT)/build
VENV         := $(ROOT)/.venv
PYTHON       ?= python3
PY           := $(VENV)/bin/python
BUILD_ID     := $(shell git -C $(ROOT) describe --always --dirty 2>/dev/null || echo unknown)

APT_PACKAGES := gcc-avr avr-libc binutils-avr simavr libsimavr-dev libelf-dev \
                pkg-config gcc make python3 python3-venv \
                qemu-system-x86 busybox-static kmod cpio xz-utils can-utils avrdude valgrind tshark gdb-avr \
                clang libclang-rt-14-dev lcov
SUDO         := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

BENCH_DIR    := harness/simbench
BENCH_BIN    := $(BUILD)/simbench/simbench
BENCH_SRC    := $(sort $(wildcard $(BENCH_DIR)/*.c))
BENCH_HDR    := $(wildcard $(BENCH_DIR)/*.h)
BENCH_CFLAGS := -std=gnu11 -O2 -g -Wall -Wextra -Werror

.PHONY: all deps apt-deps venv firmware simbench test-slow bench benchmark benchmark-quick profile flash-sim stop-sim sim-status test vcan guest test-live \
        clean distclean

all: firmware simbench

deps: apt-deps venv

apt-deps:
	@command -v dpkg-query >/dev/null || { echo "make deps: this is not a Debian/Ubuntu system;" \
	  "install by hand: $(APT_PACKAGES)"; exit 1; }
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing apt packages:$$missing"; \
	  echo "wireshark-common wireshark-common/install-setuid boolean false" | $(SUDO) debconf-set-selections; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $$missing; \
	fi

$(VENV)/.installed: pyproject.toml
	@[ -x $(PY) ] || $(PYTHON) -m venv $(VENV)
	@$(PY) -m pip install -q --upgrade pip
	@$(PY) -m pip install -q -e '.[test]'
	@touch $@

venv: $(VENV)/.installed

firmware: apt-deps venv
	@$(MAKE) --no-print-directory -C firmware BUILD=$(BUILD)/firmware BUILD_ID=$(BUILD_ID) $(if $(DBC),DBC=$(abspath $(DBC)))

simbench: $(BENCH_BIN)

$(BENCH_BIN): $(BENCH_SRC) $(BENCH_HDR) Makefile | apt-deps
	@mkdir -p $(@D)
	@echo "  CC    simbench"
	@$(CC) $(BENCH_CFLAGS) $$(pkg-config --cflags simavr) -o $@ $(BENCH_SRC) -lsimavr -lelf -pthread

# The live bench where the kernel has CAN and vcan0 exists (make vcan): paced to
# the wall clock at TIME_SCALE, its CAN bus bridged to CAN_CHANNEL; otherwise the
# virtual-time bench. Then `pytest --bench live` runs the black-box tests on it.
TIME_SCALE   ?= 1.0
CAN_CHANNEL  ?= vcan0
# GDB=rim_fl (or rim_fl=1236,gateway): those chips wait for avr-gdb at their reset
# vector; flash-sim prints the avr-gdb line to type (docs/debugging.md)
GDB          ?=
SIM_GDB      := $(if $(GDB),--gdb $(GDB))

flash-sim: deps firmware simbench
	@if $(PY) -c 'import socket, sys; s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW); s.bind((sys.argv[1],))' \
	    $(CAN_CHANNEL) 2>/dev/null; then \
	  $(PY) -m harness sim start --live --can-channel $(CAN_CHANNEL) --time-scale $(TIME_SCALE) $(SIM_GDB); \
	else \
	  echo "flash-sim: no $(CAN_CHANNEL) here (no SocketCAN, or no such interface: make vcan); starting the virtual-time bench"; \
	  $(PY) -m harness sim start $(SIM_GDB); \
	fi

stop-sim: venv
	@$(PY) -m harness sim stop

# The benchmark (docs/performance.md): figures for this machine, not a test.
bench benchmark: deps firmware simbench
	@$(PY) -m harness benchmark --json $(BUILD)/benchmark.json

benchmark-quick: deps firmware simbench
	@$(PY) -m harness benchmark --quick --json $(BUILD)/benchmark-quick.json

# callgrind's instruction counts for two fixed workloads (docs/performance.md
# "Profile"): repeatable where wall time is not.
profile: deps firmware simbench
	@$(PY) tools/profile-bench

# Coverage-guided fuzzing of the firmware's parsers (docs/fuzzing.md): each
# target SECONDS s with libFuzzer + ASan/UBSan; prints executions per target.
SECONDS      ?= 60
fuzz: deps firmware
	@$(MAKE) --no-print-directory -C fuzz run BUILD=$(BUILD)/fuzz GEN=$(BUILD)/firmware/gen SECONDS=$(SECONDS)

.PHONY: fuzz

# Mutation testing of the safety C (docs/mutation.md): universalmutator's
# mutants against the host tests and fuzz corpora, a seeded sample per file
# (60 of decision.c and rx_check.c, 30 of the others; MUTANTS=N: N of each);
# report in build/mutation/report.md. Not part of make test.
MUTANTS      ?=
mutation: deps firmware
	@[ -x $(VENV)/bin/mutate ] || $(PY) -m pip install -q -e '.[test,mutation]'
	@nice -n 19 $(PY) tools/mutation/run.py $(if $(MUTANTS),--sample $(MUTANTS)) $(MUTATION_FILES)

.PHONY: mutation

sim-status: venv
	@$(PY) -m harness sim status

# on every core (pytest-xdist); TEST_JOBS=0 runs it in one process, TEST_JOBS=N in N
TEST_JOBS    ?= auto
# make test-slow: the tests that build or start something of their own (the
# distributed sweep's dask scheduler and workers, the fuzz targets, the 50 ms DBC
# firmware) and the four longest end-to-end tests (11-20 s each), kept out of make
# test's 5 minutes; .ci/run runs both.
test: deps firmware simbench
	@$(PY) -m pytest -n $(TEST_JOBS) --dist loadgroup -m "not slow"

test-slow: deps firmware simbench
	@$(PY) -m pytest -n $(TEST_JOBS) --dist loadgroup -m slow

# Firmware coverage on the real images (docs/coverage.md): make test's suite with
# every bench recording the flash words it executed (HARNESS_COVERAGE_DIR) and the
# slow tests written for lines the suite missed (tests/test_coverage_gaps.py; and
# tests/test_secoc.py's, the only ones with authentic SecOC frames), then
# an lcov tracefile per image, summary.json and genhtml's HTML in build/coverage/.
# A failing test is reported (the exit status) after the report is written.
COVERAGE_DIR := $(BUILD)/coverage
coverage: deps firmware simbench
	@rm -rf $(COVERAGE_DIR)
	@HARNESS_COVERAGE_DIR=$(COVERAGE_DIR)/raw $(PY) -m pytest -n $(TEST_JOBS) --dist loadgroup -m "not slow"; \
	  st=$$?; HARNESS_COVERAGE_DIR=$(COVERAGE_DIR)/raw $(PY) -m pytest -n $(TEST_JOBS) -m slow \
	    tests/test_coverage_gaps.py tests/test_coverage.py tests/test_secoc.py || st=1; \
	  $(PY) -m harness coverage $(COVERAGE_DIR)/raw --out $(COVERAGE_DIR) --html && exit $$st

.PHONY: coverage

# The QEMU guest with real SocketCAN (vcan0) for tests/live: a Debian kernel
# and a busybox initramfs in build/guest (docs/guest.md). Quick once built.
guest: apt-deps
	@tools/guest/build-guest

# tests/live inside the guest (this kernel may have no CAN; on the host
# `make test` skips tests/live with the reason), then the HIL dry run there: the
# live simulator on vcan0 plays the boards, tests/test_blackbox.py runs against
# it with --bench live and --bench hil at LIVE_TIME_SCALE (Python is 10-40x
# slower in the guest). The host's --bench sim run first computes the plant's
# frames and the oracle's verdicts that the guest reuses (build/blackbox/).
# 0.05: at 0.1 the guest's live simulator fell behind the wall clock (a fresh clone,
# 2026-12-17: 29.85 virtual s of the two HIL passes took 549.7 wall s instead of
# 298.5, the pacer 251 s behind, and the UART pass then saw triggers 43-60 ms late
# and no GW_RejectCounters); the slower clock gives it twice the room.
LIVE_TIME_SCALE ?= 0.05
# The guest's whole run (tests/live 260-270 s, then the HIL dry runs: 198 + 206 s at
# time scale 0.1, about twice that at 0.05) on this 2-core machine ran into the
# guest's default 600 s: GUEST_TIMEOUT gives it room (the CI limit is 90 min).
GUEST_TIMEOUT ?= 2400
test-live: deps firmware simbench guest
	@$(PY) -m pytest -q -p no:cacheprovider tests/test_blackbox.py
	@GUEST_TIMEOUT=$(GUEST_TIMEOUT) tools/guest/run-in-guest sh -c '$(PY) -m pytest -q tests/live; rc=$$?; \
	  tools/hil-dry-run $(LIVE_TIME_SCALE) || exit 1; exit $$rc'

# A virtual CAN interface for live inspection (candump vcan0); needs root and a
# kernel with CAN support (many CI kernels and WSL2 have none: make test-live).
vcan:
	@if ip link show vcan0 >/dev/null 2>&1; then echo "vcan0 exists"; exit 0; fi; \
	$(SUDO) modprobe vcan 2>/dev/null; \
	if ! $(SUDO) ip link add dev vcan0 type vcan 2>/tmp/vcan.err; then \
	  echo "make vcan: cannot create vcan0: $$(cat /tmp/vcan.err)"; \
	  echo "  (root is needed, and a kernel with CAN support; without it use make test-live)"; exit 1; fi; \
	$(SUDO) ip link set up vcan0 && echo "vcan0 up"

# Real boards (docs/hil.md): one board at a time, through an ISP programmer, with
# the simulator's images (build/firmware: the .hex for the flash, the ELF's
# .eeprom section for the EEPROM, which carries the gateway's bench key).
#   make flash-hw BOARD=gateway [PROGRAMMER=avrispmkII] [PORT=usb] [FUSES=1]
# BOARD: gateway (AT90CAN128), transmitter or rim (ATmega128RFA1; the four rims
# share the image and tell their wheel from the strap pins PG1:PG0).
# FUSES=1 also writes the fuses: LFUSE/HFUSE/EFUSE_<board> below, for a 16 MHz
# crystal (gateway) and the transceiver's 16 MHz crystal clock (ATmega128RFA1).
# DRY_RUN=1 prints the avrdude command instead of running it.
AVRDUDE      ?= avrdude
PROGRAMMER   ?= avrispmkII
PORT         ?= usb
BITCLOCK     ?=
FUSES        ?= 0
DRY_RUN      ?= 0
# AT90CAN128 datasheet, "Fuse bits": external crystal 8-16 MHz, slow rising power
# (CKSEL 1111, SUT 11), CKDIV8 off; JTAG off, SPI programming on, boot reset off;
# brown-out off, as shipped.
LFUSE_gateway     ?= 0xFF
HFUSE_gateway     ?= 0xD9
EFUSE_gateway     ?= 0xFF
# ATmega128RFA1 datasheet, "Fuse bits": transceiver oscillator (CKSEL 0110, the
# 16 MHz crystal of the radio), SUT 11, CKDIV8 off; JTAG off, SPI on; BOD 1.8 V.
LFUSE_transmitter ?= 0xF6
HFUSE_transmitter ?= 0xD9
EFUSE_transmitter ?= 0xFE
LFUSE_rim         ?= $(LFUSE_transmitter)
HFUSE_rim         ?= $(HFUSE_transmitter)
EFUSE_rim         ?= $(EFUSE_transmitter)
MCU_gateway       := at90can128
MCU_transmitter   := m128rfa1
MCU_rim           := m128rfa1
OBJCOPY_AVR       ?= avr-objcopy

flash-hw: firmware
	@case "$(BOARD)" in gateway|transmitter|rim) ;; \
	  *) echo "make flash-hw: BOARD=gateway, transmitter or rim (one board at a time; got '$(BOARD)')"; exit 2;; esac
	@if [ "$(DRY_RUN)" != 1 ] && ! command -v $(AVRDUDE) >/dev/null; then \
	  echo "make flash-hw: $(AVRDUDE) is missing (apt-get install avrdude, or make deps)"; exit 2; fi
	@case "$(PORT)" in /dev/*) [ -e "$(PORT)" ] || { echo "make flash-hw: no programmer at PORT=$(PORT)" \
	  "(no such device; plugged in? PORT=usb for a USB programmer)"; exit 2; };; esac
	@mkdir -p $(BUILD)/hw
	@$(OBJCOPY_AVR) -O ihex -j .eeprom --change-section-lma .eeprom=0 \
	  $(BUILD)/firmware/$(BOARD).elf $(BUILD)/hw/$(BOARD).eep
	@cmd="$(AVRDUDE) -c $(PROGRAMMER) -P $(PORT) -p $(MCU_$(BOARD))$(if $(BITCLOCK), -B $(BITCLOCK)) \
	  -U flash:w:$(BUILD)/firmware/$(BOARD).hex:i -U eeprom:w:$(BUILD)/hw/$(BOARD).eep:i"; \
	if [ "$(FUSES)" = 1 ]; then cmd="$$cmd -U lfuse:w:$(LFUSE_$(BOARD)):m -U hfuse:w:$(HFUSE_$(BOARD)):m \
	  -U efuse:w:$(EFUSE_$(BOARD)):m"; fi; \
	if [ "$(DRY_RUN)" = 1 ]; then echo "$$cmd"; exit 0; fi; \
	echo "$$cmd"; \
	$$cmd || { echo "make flash-hw: avrdude failed (programmer $(PROGRAMMER) at $(PORT); see above)"; exit 1; }; \
	rm -f $(BUILD)/hil/tester_fv.json   # a fresh EEPROM: the gateway's last accepted FV is gone

clean:
	@[ ! -x $(PY) ] || $(PY) -m harness sim stop --quiet || true
	rm -rf $(BUILD)

distclean: clean
	rm -rf $(VENV) *.egg-info
