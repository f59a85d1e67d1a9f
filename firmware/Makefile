# The link node's firmware: one portable core (src/), built for the host as a shared library
# that firmware_sim's C engine runs, and for an STM32G4 (Cortex-M4F) board. docs/firmware.md.
#
#   make                 build/host/libstewart_link.so (double) and libstewart_link_f32.so
#   make target          build/stm32g4/link.elf with the arm-none-eabi toolchain; prints flash and RAM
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

# the target: a Cortex-M4F, single precision, every unused function dropped
ARM_CC := arm-none-eabi-gcc
ARM_SIZE := arm-none-eabi-size
M4 := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
ARM_CFLAGS := -std=c11 -O2 $(M4) $(WARNINGS) $(EXACT) -DLINK_FLOAT32 -ffunction-sections -fdata-sections \
	-Isrc -I$(PROTOCOL)
ARM_LDFLAGS := $(M4) -nostartfiles -Wl,--gc-sections -Ltarget
STM32G4 := $(wildcard target/stm32g4/*.c)
QEMU := qemu-system-arm -M mps2-an386 -nographic -semihosting-config enable=on,target=native -icount shift=0

.PHONY: all host target qemu-check clean
all: host
host: $(BUILD)/host/libstewart_link.so $(BUILD)/host/libstewart_link_f32.so

$(BUILD)/host/libstewart_link.so: $(CORE) host/link_host.c $(HEADERS)
	@mkdir -p $(@D)
	$(CC) $(HOST_CFLAGS) -shared -o $@ $(CORE) host/link_host.c -lm

$(BUILD)/host/libstewart_link_f32.so: $(CORE) host/link_host.c $(HEADERS)
	@mkdir -p $(@D)
	$(CC) $(HOST_CFLAGS) -DLINK_FLOAT32 -shared -o $@ $(CORE) host/link_host.c -lm

target: $(BUILD)/stm32g4/link.elf
	$(ARM_SIZE) $<
	@$(ARM_SIZE) -A $< | awk '/^\.(isr_vector|text|ARM.exidx|init_array|fini_array|data) / {flash += $$2} \
		/^\.(data|bss) / {ram += $$2} END {printf "flash %d bytes, RAM %d bytes (without the stack)\n", flash, ram}'

$(BUILD)/stm32g4/link.elf: $(CORE) $(STM32G4) $(HEADERS) $(wildcard target/*.h target/stm32g4/*.h) target/sections.ld
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -Itarget/stm32g4 $(ARM_LDFLAGS) -specs=nano.specs -specs=nosys.specs \
		-Ttarget/stm32g4/stm32g4.ld -o $@ $(CORE) $(STM32G4) -lm

# the differential test's vectors (written by the Python reference; VECTORS=FILE plays others),
# played by the core on an emulated Cortex-M4 (QEMU): exit 1 on any mismatch
VECTORS ?= $(BUILD)/qemu/vectors.c
qemu-check: $(BUILD)/qemu/check.elf
	$(QEMU) -kernel $<

$(BUILD)/qemu/vectors.c: FORCE
	@mkdir -p $(@D)
	cd .. && $(PYTHON) -m harness.vectors $(abspath $@)

$(BUILD)/qemu/check.elf: $(CORE) qemu/check.c qemu/startup.c qemu/check.h target/cortex_m4f.h $(VECTORS) $(HEADERS) FORCE
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -Iqemu $(ARM_LDFLAGS) -specs=rdimon.specs -Tqemu/mps2.ld -o $@ \
		$(CORE) qemu/check.c qemu/startup.c $(VECTORS) -lm

FORCE:

clean:
	rm -rf $(BUILD)
