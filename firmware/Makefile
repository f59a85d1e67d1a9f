# The link node's firmware: one portable core (src/), built for the host as a shared library
# that firmware_sim's C engine runs, and for an STM32G4 (Cortex-M4F) board. docs/firmware.md.
#
#   make                 build/host/libstewart_link.so (double) and libstewart_link_f32.so
#   make target          build/stm32g4/link.elf with the arm-none-eabi toolchain; prints its size
#   make qemu-check      the differential test's vectors on an emulated Cortex-M4 (QEMU mps2-an386)
#   make BUILD=DIR ...   build elsewhere (the tests build into a temporary directory)

BUILD ?= build
PYTHON ?= python3
PROTOCOL := ../protocol/c
CORE := $(wildcard src/*.c) $(PROTOCOL)/stewart.c $(PROTOCOL)/stewart_e2e.c
HEADERS := $(wildcard src/*.h host/*.h) $(PROTOCOL)/stewart.h $(PROTOCOL)/stewart_e2e.h
WARNINGS := -Wall -Wextra -Werror
# no fused multiply-add, no reassociation: the double build computes what Python computes
EXACT := -ffp-contract=off -fno-fast-math

CC ?= cc
HOST_CFLAGS := -std=c11 -O2 -fPIC $(WARNINGS) $(EXACT) -Isrc -Ihost -I$(PROTOCOL)

.PHONY: all host target qemu-check clean
all: host
host: $(BUILD)/host/libstewart_link.so $(BUILD)/host/libstewart_link_f32.so

$(BUILD)/host/libstewart_link.so: $(CORE) host/link_host.c $(HEADERS)
	@mkdir -p $(@D)
	$(CC) $(HOST_CFLAGS) -shared -o $@ $(CORE) host/link_host.c -lm

$(BUILD)/host/libstewart_link_f32.so: $(CORE) host/link_host.c $(HEADERS)
	@mkdir -p $(@D)
	$(CC) $(HOST_CFLAGS) -DLINK_FLOAT32 -shared -o $@ $(CORE) host/link_host.c -lm

clean:
	rm -rf $(BUILD)
