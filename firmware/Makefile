# benchctl firmware: portable core + ADXL346 driver, STM32F103 board layer, host SIL, QEMU.
# Targets: host-test fw fw-qemu sil fuzz qemu-test size clean (installs nothing).
BUILD      ?= build
VERSION    ?= 1.0.0
FW_BUILD   ?= $(shell git describe --always --dirty 2>/dev/null | tr -d ',' || date -u +%F)
FUZZ_SECONDS ?= 30

CORE_SRC   := core/fw.c core/fw_tables.c core/fw_num.c core/fw_line.c core/ring.c \
              core/adxl346.c core/uart_model.c
FAKE_SRC   := fake/fake_adxl346.c
HOST_SRC   := host/vboard.c
DEFS       := -DFW_VERSION=\"$(VERSION)\" -DFW_BUILD=\"$(FW_BUILD)\"
INC        := -Icore -Ifake -Ihost

HOST_CC    ?= gcc
HOST_CFLAGS := -std=c99 -O2 -g -Wall -Wextra -Wshadow -Werror $(DEFS) $(INC)

.PHONY: all host-test sil fuzz fw fw-qemu qemu-test size clean
all: host-test fw fw-qemu sil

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
