# benchctl firmware: portable core + ADXL346 driver, STM32F103 board layer, host SIL, QEMU.
# Targets: host-test fw fw-qemu sil fuzz qemu-test size clean (installs nothing).
BUILD      ?= build
VERSION    ?= 1.0.0
# build id in *IDN?: git describe, else the UTC date (no commas or blanks)
FW_BUILD   ?= $(shell (git describe --always --dirty 2>/dev/null || date -u +%F) | tr -d ', ')
FUZZ_SECONDS ?= 30

CORE_SRC   := core/fw.c core/fw_tables.c core/fw_num.c core/fw_line.c core/ring.c \
              core/adxl346.c core/uart_model.c
FAKE_SRC   := fake/fake_adxl346.c
HOST_SRC   := host/vboard.c
DEFS       := -DFW_VERSION=\"$(VERSION)\" -DFW_BUILD=\"$(FW_BUILD)\"
INC        := -Icore -Ifake -Ihost

HOST_CC    ?= gcc
HOST_CFLAGS := -std=c99 -O2 -g -Wall -Wextra -Wshadow -Werror $(DEFS) $(INC)

.PHONY: all host-test sil fuzz fw fw-qemu qemu-test sil-test size flash flash-openocd clean
all: fw

$(BUILD)/host/test_core: tests/test_core.c tests/harness.h $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) core/*.h fake/*.h host/*.h
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) -fsanitize=address,undefined -fno-sanitize-recover=all \
	  tests/test_core.c $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) -o $@

host-test: $(BUILD)/host/test_core
	$(BUILD)/host/test_core

$(BUILD)/host/benchctl-sil: host/sil.c $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) core/*.h fake/*.h host/*.h
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) host/sil.c $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) -o $@ -lutil

sil: $(BUILD)/host/benchctl-sil

# ---- STM32F103 cross build ---------------------------------------------------------------
CROSS      ?= arm-none-eabi-
CC_ARM     := $(CROSS)gcc
OBJCOPY    := $(CROSS)objcopy
SIZE       := $(CROSS)size
ARM_FLAGS  := -mcpu=cortex-m3 -mthumb -Os -g -std=c99 -Wall -Wextra -Wshadow -Werror \
              -ffreestanding -ffunction-sections -fdata-sections $(DEFS) $(INC) -Iboard/stm32f103
ARM_LDFLAGS := -nostartfiles -T board/stm32f103/stm32f103c8.ld -Wl,--gc-sections \
              --specs=nano.specs -Wl,--no-warn-rwx-segments
BOARD_SRC  := board/stm32f103/startup.c board/stm32f103/board.c board/stm32f103/main.c
FW_DEPS    := $(CORE_SRC) $(BOARD_SRC) core/*.h board/stm32f103/*.h board/stm32f103/*.ld Makefile

FW_ELF     := $(BUILD)/stm32f103/benchctl-fw.elf
QEMU_ELF   := $(BUILD)/qemu/benchctl-fw-qemu.elf

$(FW_ELF): $(FW_DEPS)
	@mkdir -p $(@D)
	$(CC_ARM) $(ARM_FLAGS) $(CORE_SRC) $(BOARD_SRC) $(ARM_LDFLAGS) -Wl,-Map=$(@:.elf=.map) -o $@

$(QEMU_ELF): $(FW_DEPS) $(FAKE_SRC) board/stm32f103/qemu.c fake/*.h
	@mkdir -p $(@D)
	$(CC_ARM) $(ARM_FLAGS) -DBOARD_QEMU $(CORE_SRC) $(FAKE_SRC) $(BOARD_SRC) board/stm32f103/qemu.c \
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
qemu-test: fw-qemu
	cd .. && python3 -m pytest -q tests/test_firmware_qemu.py tests/test_firmware_vectors.py -k "qemu"

sil-test: sil
	cd .. && python3 -m pytest -q tests/test_firmware_sil.py tests/test_firmware_vectors.py -k "sil"

clean:
	rm -rf $(BUILD)

# ---- fuzzing (clang libFuzzer + ASan/UBSan), bounded by FUZZ_SECONDS ---------------------
FUZZ_CC    ?= clang
$(BUILD)/fuzz/fuzz_parser: tests/fuzz_parser.c $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) core/*.h fake/*.h host/*.h
	@mkdir -p $(@D)
	$(FUZZ_CC) -std=c99 -O1 -g $(DEFS) $(INC) -fsanitize=fuzzer,address,undefined \
	  -fno-sanitize-recover=all tests/fuzz_parser.c $(CORE_SRC) $(FAKE_SRC) $(HOST_SRC) -o $@

fuzz: $(BUILD)/fuzz/fuzz_parser
	@mkdir -p $(BUILD)/fuzz/corpus $(BUILD)/fuzz/seed
	@for v in ../tests/vectors/*.txt; do \
	  sed -n 's/^> //p; s/^>$$//p' $$v > $(BUILD)/fuzz/seed/$$(basename $$v .txt); done
	$(BUILD)/fuzz/fuzz_parser -max_total_time=$(FUZZ_SECONDS) -max_len=512 -timeout=10 \
	  -print_final_stats=1 $(BUILD)/fuzz/corpus $(BUILD)/fuzz/seed
