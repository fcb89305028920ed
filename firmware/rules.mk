# firmware/rules.mk - owned by the firmware part (issue #3).
# Provides: firmware, flash, qemu-smoke, and C unit tests appended to TEST_C_TARGETS.
#
# Top half (helper B): the portable core's source list and its host unit tests.
# Bottom half (helper C): cross build, flash, qemu (below the marker).
.PHONY: firmware flash qemu-smoke fw-unit-tests

# ---- core sources and unit tests (helper B) ----

# Every translation unit of the portable firmware: core + drivers + the frame
# codec/CRC/generated protocol code (helper A). Ports (stm32f411, sim) add their
# own HAL sources to this list; build all of them with $(FW_INCLUDES).
FW_CORE_SRCS := $(sort $(wildcard $(ROOT)/firmware/core/*.c)) \
                $(sort $(wildcard $(ROOT)/firmware/core/generated/*.c)) \
                $(sort $(wildcard $(ROOT)/firmware/drivers/*.c))
FW_CORE_HDRS := $(wildcard $(ROOT)/firmware/core/*.h $(ROOT)/firmware/core/generated/*.h \
                           $(ROOT)/firmware/drivers/*.h)
FW_INCLUDES  := -I$(ROOT)/firmware/core -I$(ROOT)/firmware/core/generated -I$(ROOT)/firmware/drivers

FW_TEST_DIR  := $(ROOT)/tests/firmware
FW_TEST_SRCS := $(sort $(wildcard $(FW_TEST_DIR)/*.c))
FW_TEST_BIN  := $(BUILD)/firmware-tests/fw_unit_tests
FW_TEMPLATE_OBJ := $(BUILD)/firmware-tests/hal_template.o

$(FW_TEST_BIN): $(FW_CORE_SRCS) $(FW_CORE_HDRS) $(FW_TEST_SRCS) $(wildcard $(FW_TEST_DIR)/*.h)
	@mkdir -p $(dir $@)
	$(HOST_CC) $(HOST_CFLAGS) -DMANDUCA_GIT_SHA=\"unittest\" $(FW_INCLUDES) -I$(FW_TEST_DIR) \
	  $(FW_CORE_SRCS) $(FW_TEST_SRCS) -lm -o $@

# The template port must compile (it is the porting guide).
$(FW_TEMPLATE_OBJ): $(ROOT)/firmware/ports/template/hal_template.c $(ROOT)/firmware/core/hal.h
	@mkdir -p $(dir $@)
	$(HOST_CC) $(HOST_CFLAGS) $(FW_INCLUDES) -c $< -o $@

fw-unit-tests: $(FW_TEST_BIN) $(FW_TEMPLATE_OBJ)
	$(FW_TEST_BIN)

TEST_C_TARGETS += fw-unit-tests

# ---- cross build (helper C) ----
# Everything below is helper C's: the STM32F411 cross build with its size
# budget, the QEMU image, `make flash`, `make qemu-smoke`, and their test targets.

FW_OUT        := $(BUILD)/firmware
FW_PORT_DIR   := $(ROOT)/firmware/ports/stm32f411
FW_PORT_SRCS  := $(sort $(wildcard $(FW_PORT_DIR)/*.c))
FW_PORT_HDRS  := $(wildcard $(FW_PORT_DIR)/*.h)
FW_LDSCRIPT   := $(FW_PORT_DIR)/stm32f411re.ld
FW_IMAGE      := $(FW_OUT)/manduca-nucleo-f411re
FW_QEMU_ELF   := $(FW_OUT)/manduca-qemu.elf
FW_FLASH_MAX  := 32768
FW_RAM_MAX    := 8192
ARM_SIZE      := arm-none-eabi-size
ARM_OBJCOPY   := arm-none-eabi-objcopy
ARM_OBJDUMP   := arm-none-eabi-objdump
ARM_CPU       := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
ARM_CFLAGS    := -std=c11 -Wall -Wextra -Werror -Os -g3 $(ARM_CPU) --specs=nano.specs \
                 -ffunction-sections -fdata-sections -fno-common -MMD -MP
ARM_LDFLAGS   := $(ARM_CPU) --specs=nano.specs -nostartfiles -T$(FW_LDSCRIPT) \
                 -Wl,--gc-sections -Wl,--no-warn-rwx-segments

# The commit the image is built from; the objects rebuild when it changes.
FW_GIT_SHA    := $(shell git -C $(ROOT) rev-parse --short=12 HEAD 2>/dev/null || echo unknown)
FW_SHA_STAMP  := $(FW_OUT)/git-sha-$(FW_GIT_SHA)
FW_ALL_SRCS   := $(FW_CORE_SRCS) $(FW_PORT_SRCS)

$(FW_SHA_STAMP):
	@mkdir -p $(dir $@) && rm -f $(FW_OUT)/git-sha-* && touch $@

# $(1) = image tag (board|qemu), $(2) = extra defines
define fw_objects
$(FW_OUT)/obj-$(1)/%.o: $(ROOT)/%.c $(FW_SHA_STAMP)
	@mkdir -p $$(dir $$@)
	$$(ARM_CC) $$(ARM_CFLAGS) $(2) -DMANDUCA_GIT_SHA=\"$$(FW_GIT_SHA)\" $$(FW_INCLUDES) \
	  -I$$(FW_PORT_DIR) -c $$< -o $$@
FW_OBJS_$(1) := $$(patsubst $$(ROOT)/%.c,$$(FW_OUT)/obj-$(1)/%.o,$$(FW_ALL_SRCS))
-include $$(FW_OBJS_$(1):.o=.d)
endef
$(eval $(call fw_objects,board,))
$(eval $(call fw_objects,qemu,-DMANDUCA_QEMU))

$(FW_IMAGE).elf: $(FW_OBJS_board) $(FW_LDSCRIPT)
	$(ARM_CC) $(ARM_LDFLAGS) -Wl,-Map=$(FW_IMAGE).map $(FW_OBJS_board) -lm -o $@

$(FW_QEMU_ELF): $(FW_OBJS_qemu) $(FW_LDSCRIPT)
	$(ARM_CC) $(ARM_LDFLAGS) -Wl,-Map=$(FW_OUT)/manduca-qemu.map $(FW_OBJS_qemu) -lm -o $@

$(FW_IMAGE).bin: $(FW_IMAGE).elf
	$(ARM_OBJCOPY) -O binary --gap-fill 0xFF $< $@

$(FW_IMAGE).hex: $(FW_IMAGE).elf
	$(ARM_OBJCOPY) -O ihex $< $@

# What `make flash` writes: sector 0 and the rest as two .bin files, each at its own
# address, so that no tool fills or erases sector 1 (the configuration) between them.
# <image>.segments lists "ADDRESS FILE" per line (flash.sh and host/flashing.py read it).
$(FW_IMAGE).segments: $(FW_IMAGE).elf
	$(ARM_OBJCOPY) -O binary -j .isr_vector $< $(FW_IMAGE).s0.bin
	$(ARM_OBJCOPY) -O binary --gap-fill 0xFF -R .isr_vector $< $(FW_IMAGE).app.bin
	$(ARM_OBJDUMP) -h $< | awk -v s0=$(notdir $(FW_IMAGE)).s0.bin -v app=$(notdir $(FW_IMAGE)).app.bin \
	  '$$2 == ".isr_vector" { a0 = $$5 } $$2 == ".text" { a1 = $$5 } \
	   END { if (a0 == "" || a1 == "") exit 1; printf "0x%s %s\n0x%s %s\n", a0, s0, a1, app }' > $@

# Prints the size and fails when flash (text+data) or static RAM (data+bss) is over budget.
define fw_budget
	@$(ARM_SIZE) $(1) | awk -v name=$(notdir $(1)) -v fmax=$(FW_FLASH_MAX) -v rmax=$(FW_RAM_MAX) \
	  'NR == 2 { flash = $$1 + $$2; ram = $$2 + $$3; \
	    printf "%s: flash %d B (text %d + data %d) of %d, static RAM %d B (data %d + bss %d) of %d\n", \
	      name, flash, $$1, $$2, fmax, ram, $$2, $$3, rmax; \
	    if (flash > fmax || ram > rmax) { \
	      printf "!!! %s is over budget: flash %d/%d B, RAM %d/%d B\n", name, flash, fmax, ram, rmax; exit 1 } }'
endef

firmware: $(FW_IMAGE).elf $(FW_IMAGE).bin $(FW_IMAGE).hex $(FW_IMAGE).segments $(FW_QEMU_ELF)
	$(call fw_budget,$(FW_IMAGE).elf)
	$(call fw_budget,$(FW_QEMU_ELF))

# ---- make flash: PROBE=openocd (default) or PROBE=st-flash; verifies what it wrote
PROBE ?= openocd
OPENOCD_CFG ?= board/st_nucleo_f4.cfg

flash: firmware
	@$(SHELL) $(FW_PORT_DIR)/flash.sh "$(PROBE)" "$(FW_IMAGE)" "$(OPENOCD_CFG)"

# ---- make qemu-smoke: boot the QEMU image, talk to it over USART2
QEMU_SYSTEM_ARM ?= qemu-system-arm

qemu-smoke: $(FW_QEMU_ELF) $(STAMP)
	@$(ARM_SIZE) $(FW_QEMU_ELF) >/dev/null
	MANDUCA_QEMU_ELF=$(FW_QEMU_ELF) MANDUCA_QEMU_SHA=$(FW_GIT_SHA) $(PY) -m tests.qemu.run_smoke

# ---- test targets (each prints "N passed, N failed")
fw-cross-test: firmware
	@echo "firmware cross-build and budget check: 1 passed, 0 failed"

# A missing tool skips loudly; with MANDUCA_REQUIRE_TOOLS=1 (CI) it is a failure.
# $(1) = tool, $(2) = what is not checked, $(3) = packages
define tool_missing
	@if [ "$${MANDUCA_REQUIRE_TOOLS:-0}" != 0 ]; then \
	  echo "error: $(1) not found, so these cannot run: $(2) (MANDUCA_REQUIRE_TOOLS is set); hint: apt-get install $(3)"; \
	  echo "0 passed, 1 failed"; exit 1; fi; \
	echo "!!! NOTICE: $(1) not found, SKIPPED: $(2) (apt-get install $(3))"; echo "0 passed, 0 failed"
endef

fw-cross-skip:
	$(call tool_missing,$(ARM_CC),the STM32F411 cross-build with its 32 KiB/8 KiB budget check and qemu-smoke,gcc-arm-none-eabi libnewlib-arm-none-eabi)

qemu-smoke-skip:
	$(call tool_missing,$(QEMU_SYSTEM_ARM),qemu-smoke (HELLO/PING/INFO/sensor faults on the real ARM image),qemu-system-arm)

# The port's own logic on the host (STM32 addresses mmap'ed): the flash config log
# with emulated erase/program, and the I2C1 / USART2 interrupt state machines.
FW_PORT_HOST_TESTS := $(FW_OUT)/host/flash_config_test $(FW_OUT)/host/isr_test
$(FW_OUT)/host/flash_config_test: $(ROOT)/tests/qemu/host_flash_config.c $(FW_PORT_DIR)/flash_config.c $(FW_PORT_HDRS)
	@mkdir -p $(dir $@)
	$(HOST_CC) -std=c11 -Wall -Wextra -Werror -O2 -g $(FW_INCLUDES) -I$(FW_PORT_DIR) \
	  $(ROOT)/tests/qemu/host_flash_config.c $(FW_PORT_DIR)/flash_config.c -o $@
FW_ISR_TEST_SRCS := $(ROOT)/tests/qemu/host_port_isr.c $(ROOT)/tests/qemu/fake_i2c_bus.c \
                    $(FW_PORT_DIR)/i2c.c $(FW_PORT_DIR)/uart.c
$(FW_OUT)/host/isr_test: $(FW_ISR_TEST_SRCS) $(ROOT)/tests/qemu/fake_i2c_bus.h $(FW_PORT_HDRS)
	@mkdir -p $(dir $@)
	$(HOST_CC) -std=c11 -Wall -Wextra -Werror -O2 -g $(FW_INCLUDES) -I$(FW_PORT_DIR) \
	  $(FW_ISR_TEST_SRCS) -o $@

fw-port-host-test: $(FW_PORT_HOST_TESTS)
	@rm -f $(FW_OUT)/host/results.txt; bad=0; for t in $(FW_PORT_HOST_TESTS); do \
	  $$t | tee -a $(FW_OUT)/host/results.txt; [ $${PIPESTATUS[0]} = 0 ] || bad=1; done; \
	  awk -v bad=$$bad '/ passed, .* failed$$/ { p += $$1; f += $$3 } \
	    END { if (bad && !f) f = 1; printf "stm32f411 port host tests: %d passed, %d failed\n", p, f; exit f > 0 }' \
	  $(FW_OUT)/host/results.txt
TEST_C_TARGETS += fw-port-host-test

.PHONY: fw-cross-test fw-cross-skip qemu-smoke-skip fw-port-host-test
ifneq ($(shell command -v $(ARM_CC) 2>/dev/null),)
TEST_C_TARGETS += fw-cross-test
ifneq ($(shell command -v $(QEMU_SYSTEM_ARM) 2>/dev/null),)
TEST_C_TARGETS += qemu-smoke
else
TEST_C_TARGETS += qemu-smoke-skip
endif
else
TEST_C_TARGETS += fw-cross-skip
endif

# ---- make bench: host build of the core on a fake port, for callgrind (tests/bench/bench_firmware.py)
FW_BENCH_SRC := $(ROOT)/tests/bench/bench_firmware_tick.c
FW_BENCH_BIN := $(FW_OUT)/bench/fw_tick_bench

$(FW_BENCH_BIN): $(FW_CORE_SRCS) $(FW_CORE_HDRS) $(FW_BENCH_SRC)
	@mkdir -p $(dir $@)
	$(HOST_CC) $(HOST_CFLAGS) $(FW_INCLUDES) $(FW_CORE_SRCS) $(FW_BENCH_SRC) -lm -o $@

# The same load on the emulator's sim port and plant (hil_sim/rules.mk builds them into the .so;
# here they are linked into one program so callgrind sees app_tick directly).
FW_BENCH_SIM_SRC  := $(ROOT)/tests/bench/bench_firmware_sim.c
FW_BENCH_SIM_BIN  := $(FW_OUT)/bench/fw_tick_bench_sim
FW_BENCH_SIM_DEPS := $(sort $(wildcard $(ROOT)/firmware/ports/sim/*.c $(ROOT)/hil_sim/csrc/*.c))

$(FW_BENCH_SIM_BIN): $(FW_CORE_SRCS) $(FW_CORE_HDRS) $(FW_BENCH_SIM_DEPS) $(FW_BENCH_SIM_SRC)
	@mkdir -p $(dir $@)
	$(HOST_CC) $(HOST_CFLAGS) $(FW_INCLUDES) -I$(ROOT)/firmware/ports/sim -I$(ROOT)/hil_sim/csrc \
	  $(FW_CORE_SRCS) $(FW_BENCH_SIM_DEPS) $(FW_BENCH_SIM_SRC) -lm -o $@

fw-bench: $(FW_BENCH_BIN) $(if $(FW_BENCH_SIM_DEPS),$(FW_BENCH_SIM_BIN)) \
          $(if $(shell command -v $(ARM_CC) 2>/dev/null),firmware)
.PHONY: fw-bench
BENCH_PREREQS += fw-bench
