# benchctl firmware: portable core + ADXL346 driver, STM32F103 board layer, host SIL, QEMU.
# Targets: host-test fw fw-qemu sil fuzz qemu-test size clean (installs nothing).
BUILD      ?= build
VERSION    ?= 1.0.0
# build id in *IDN?: git describe, else the UTC date (no commas or blanks)
FW_BUILD   ?= $(shell (git describe --always --dirty 2>/dev/null || date -u +%F) | tr -d ', ')
FUZZ_SECONDS ?= 30
.DEFAULT_GOAL := all

CORE_SRC   := core/fw.c core/fw_tables.c core/fw_num.c core/fw_line.c core/ring.c \
              core/adxl346.c core/uart_model.c
FAKE_SRC   := fake/fake_adxl346.c
HOST_SRC   := host/vboard.c
DEFS       := -DFW_VERSION=\"$(VERSION)\" -DFW_BUILD=\"$(FW_BUILD)\"
INC        := -Icore -Ifake -Ihost
# Object paths in the debug info relative to this directory: the ELF does not depend on
# where the tree is checked out (two builds in different directories are byte-identical).
REPRO      := -ffile-prefix-map=$(CURDIR)=.

# The version/build defines are an input of every binary: the stamp file holds them and is
# rewritten only when they change, so `make fw VERSION=1.0.1` rebuilds and a repeated
# `make fw` does nothing.
DEFS_STAMP := $(BUILD)/defs.stamp
$(DEFS_STAMP): FORCE
	@mkdir -p $(@D)
	@echo '$(DEFS)' | cmp -s - $@ || echo '$(DEFS)' > $@
FORCE:

HOST_CC    ?= gcc
HOST_CFLAGS := -std=c99 -O2 -g -Wall -Wextra -Wshadow -Werror $(REPRO) $(DEFS) $(INC)

.PHONY: all host-test sil fuzz fw fw-qemu qemu-test sil-test size flash flash-openocd clean FORCE
all: fw

$(BUILD)/host/test_core: tests/test_core.c tests/*.h $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) core/*.h fake/*.h host/*.h $(DEFS_STAMP)
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) -fsanitize=address,undefined -fno-sanitize-recover=all \
	  tests/test_core.c $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) -o $@

# The board layer on the host: board.c against the register model of tests/test_board.c
BOARD_TEST_SRC := tests/test_board.c board/stm32f103/board.c core/ring.c core/fw_tables.c
$(BUILD)/host/test_board: $(BOARD_TEST_SRC) tests/*.h board/stm32f103/*.h core/*.h $(DEFS_STAMP)
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) -D_POSIX_C_SOURCE=200809L -Iboard/stm32f103 -Itests \
	  -include tests/board_model.h -fsanitize=address,undefined -fno-sanitize-recover=all \
	  $(BOARD_TEST_SRC) -pthread -o $@

host-test: $(BUILD)/host/test_core $(BUILD)/host/test_board
	$(BUILD)/host/test_core
	$(BUILD)/host/test_board

$(BUILD)/host/benchctl-sil: host/sil.c $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) core/*.h fake/*.h host/*.h $(DEFS_STAMP)
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) host/sil.c $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) -o $@ -lutil

sil: $(BUILD)/host/benchctl-sil

# ---- STM32F103 cross build ---------------------------------------------------------------
CROSS      ?= arm-none-eabi-
CC_ARM     := $(CROSS)gcc
OBJCOPY    := $(CROSS)objcopy
SIZE       := $(CROSS)size
ARM_FLAGS  := -mcpu=cortex-m3 -mthumb -Os -g -std=c99 -Wall -Wextra -Wshadow -Werror \
              -ffreestanding -ffunction-sections -fdata-sections $(REPRO) $(DEFS) $(INC) \
              -Iboard/stm32f103
ARM_LDFLAGS := -nostartfiles -T board/stm32f103/stm32f103c8.ld -Wl,--gc-sections \
              --specs=nano.specs -Wl,--no-warn-rwx-segments
BOARD_SRC  := board/stm32f103/startup.c board/stm32f103/board.c board/stm32f103/main.c
FW_DEPS    := $(CORE_SRC) $(BOARD_SRC) core/*.h board/stm32f103/*.h board/stm32f103/*.ld Makefile \
              $(DEFS_STAMP)
# the QEMU build starts its SysTick millisecond counter 1 s before the 32-bit wrap, so every
# QEMU session runs the tick arithmetic across it (2^32 - 1000)
QEMU_DEFS  := -DBOARD_QEMU -DBOARD_MS_START=0xFFFFFC18u

FW_ELF     := $(BUILD)/stm32f103/benchctl-fw.elf
QEMU_ELF   := $(BUILD)/qemu/benchctl-fw-qemu.elf

$(FW_ELF): $(FW_DEPS)
	@mkdir -p $(@D)
	$(CC_ARM) $(ARM_FLAGS) $(CORE_SRC) $(BOARD_SRC) $(ARM_LDFLAGS) -Wl,-Map=$(@:.elf=.map) -o $@

$(QEMU_ELF): $(FW_DEPS) $(FAKE_SRC) board/stm32f103/qemu.c fake/*.h
	@mkdir -p $(@D)
	$(CC_ARM) $(ARM_FLAGS) $(QEMU_DEFS) $(CORE_SRC) $(FAKE_SRC) $(BOARD_SRC) board/stm32f103/qemu.c \
	  $(ARM_LDFLAGS) -Wl,-Map=$(@:.elf=.map) -o $@

%.bin: %.elf
	$(OBJCOPY) -O binary $< $@
%.hex: %.elf
	$(OBJCOPY) -O ihex $< $@

# size report: flash = text + data, RAM = data + bss (+ the stack below 0x20002000)
define size_report
	@$(SIZE) $(1) | awk -v img=$(1) 'NR==2 { fl=$$1+$$2; ram=$$2+$$3; \
	  printf "%s: flash %d B of 64 KB (%.1f %%), RAM %d B static of 20 KB (%.1f %%), stack top 0x20002000\n", \
	  img, fl, 100*fl/65536, ram, 100*ram/20480 }'
endef

fw: $(FW_ELF) $(FW_ELF:.elf=.bin) $(FW_ELF:.elf=.hex)
	$(SIZE) $(FW_ELF)
	$(call size_report,$(FW_ELF))

fw-qemu: $(QEMU_ELF) $(FW_ELF)
	$(call size_report,$(QEMU_ELF))

size: fw fw-qemu

# ---- flashing a Blue Pill (ST-Link V2 on SWDIO/SWCLK/GND/3.3V) ----------------------------
flash: fw
	st-flash --reset write $(FW_ELF:.elf=.bin) 0x08000000

flash-openocd: fw
	openocd -f board/stm32f103c8_blue_pill.cfg \
	  -c "program $(FW_ELF) verify reset exit"

# ---- python-driven sessions (pytest; they skip when a tool is missing) --------------------
# The project's interpreter: the virtual environment the top-level `make venv` creates (the
# system python3 has neither pytest nor benchctl). PROJECT_PYTHON=... to use another one.
PROJECT_PYTHON ?= $(abspath ../.venv/bin/python)
PYTEST_ARGS ?=
define need_python
	@test -x "$(PROJECT_PYTHON)" || { echo "firmware: no $(PROJECT_PYTHON): run 'make venv' in the repository \
root first, or set PROJECT_PYTHON=/path/to/python" >&2; exit 2; }
endef

qemu-test: fw-qemu
	$(need_python)
	cd .. && "$(PROJECT_PYTHON)" -m pytest -q tests/test_firmware_qemu.py tests/test_firmware_vectors.py \
	  -k "qemu" $(PYTEST_ARGS)

sil-test: sil
	$(need_python)
	cd .. && "$(PROJECT_PYTHON)" -m pytest -q tests/test_firmware_sil.py tests/test_firmware_vectors.py \
	  -k "sil" $(PYTEST_ARGS)

clean:
	rm -rf $(BUILD)

# ---- fuzzing (clang libFuzzer + ASan/UBSan), bounded by FUZZ_SECONDS per target ----------
# Two targets: fuzz_parser (arbitrary bytes into the command parser) and fuzz_stream (a byte
# script of configurations, streams, STOPs and injected sensor/bus/TX faults through the
# board-independent stream scheduler). Each keeps its corpus in $(BUILD)/fuzz/<target>.corpus,
# which persists between runs (only `make clean` removes it); the seeds are regenerated.
FUZZ_CC    ?= clang
FUZZ_TARGETS := fuzz_parser fuzz_stream
FUZZ_FLAGS := -std=c99 -O1 -g $(DEFS) $(INC) -fsanitize=fuzzer,address,undefined \
              -fno-sanitize-recover=all

$(BUILD)/fuzz/%: tests/%.c tests/*.h $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) core/*.h fake/*.h host/*.h $(DEFS_STAMP)
	@mkdir -p $(@D)
	$(FUZZ_CC) $(FUZZ_FLAGS) $< $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) -o $@

fuzz: $(addprefix $(BUILD)/fuzz/,$(FUZZ_TARGETS))
	@for t in $(FUZZ_TARGETS); do mkdir -p $(BUILD)/fuzz/$$t.corpus $(BUILD)/fuzz/$$t.seed; done
	@for v in ../tests/vectors/*.txt; do \
	  sed -n 's/^> //p; s/^>$$//p' $$v > $(BUILD)/fuzz/fuzz_parser.seed/$$(basename $$v .txt); done
	@printf '\001\000\010\100\002\000' > $(BUILD)/fuzz/fuzz_stream.seed/stream_done
	@printf '\003\020\002\377\005\001\002\040' > $(BUILD)/fuzz/fuzz_stream.seed/stream_faults
	@for t in $(FUZZ_TARGETS); do \
	  echo "fuzz: $$t corpus $$(ls $(BUILD)/fuzz/$$t.corpus | wc -l) files"; \
	  $(BUILD)/fuzz/$$t -max_total_time=$(FUZZ_SECONDS) -max_len=512 -timeout=10 \
	    -print_final_stats=1 $(BUILD)/fuzz/$$t.corpus $(BUILD)/fuzz/$$t.seed || exit 1; done
