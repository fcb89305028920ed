# host/rules.mk - the host's native speed-up (issue #7).
# Provides: host-native (build/host/libmanduca_ils.so) = the MILP incumbent's iterated
# local search in C (host/gaits/csrc), loaded by host/gaits/native.py through ctypes.
# Without it the host runs the numpy reference of the same search (slower, not wrong).
.PHONY: host-native

HOST_CSRC_DIR := $(ROOT)/host/gaits/csrc
HOST_ILS_LIB  := $(BUILD)/host/libmanduca_ils.so

$(HOST_ILS_LIB): $(HOST_CSRC_DIR)/ils.c $(HOST_CSRC_DIR)/ils.h
	@mkdir -p $(dir $@)
	$(HOST_CC) $(HOST_CFLAGS) -O3 -shared -I$(HOST_CSRC_DIR) $(HOST_CSRC_DIR)/ils.c -lm -o $@

host-native: $(HOST_ILS_LIB)

# C self-test of the search under AddressSanitizer + UBSan (appended to make test-c).
HOST_ILS_SELFTEST := $(BUILD)/host/ils_selftest
HOST_SAN := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer

$(HOST_ILS_SELFTEST): $(HOST_CSRC_DIR)/test/ils_selftest.c $(HOST_CSRC_DIR)/ils.c $(HOST_CSRC_DIR)/ils.h
	@mkdir -p $(dir $@)
	$(HOST_CC) $(filter-out -fPIC,$(HOST_CFLAGS)) -O1 $(HOST_SAN) -I$(HOST_CSRC_DIR) \
	  $< $(HOST_CSRC_DIR)/ils.c -lm -o $@

.PHONY: host-selftest
host-selftest: $(HOST_ILS_SELFTEST)
	$(HOST_ILS_SELFTEST)

TEST_C_TARGETS += host-selftest
