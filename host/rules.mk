# host/rules.mk - the host's native code (issue #7), loaded through ctypes.
# Provides: host-native =
#   build/host/libmanduca_ils.so: the incumbent's iterated local search in C
#     (host/gaits/native.py; without it the numpy reference runs: slower, not wrong);
#   build/host/libmanduca_bnb.so: the branch and bound of --method bnb
#     (host/gaits/bnb.py; without it `auto` solves with the MILP).
.PHONY: host-native

HOST_CSRC_DIR := $(ROOT)/host/gaits/csrc
HOST_ILS_LIB  := $(BUILD)/host/libmanduca_ils.so

$(HOST_ILS_LIB): $(HOST_CSRC_DIR)/ils.c $(HOST_CSRC_DIR)/ils.h
	@mkdir -p $(dir $@)
	$(HOST_CC) $(HOST_CFLAGS) -O3 -shared -I$(HOST_CSRC_DIR) $(HOST_CSRC_DIR)/ils.c -lm -o $@

HOST_BNB_LIB := $(BUILD)/host/libmanduca_bnb.so

$(HOST_BNB_LIB): $(HOST_CSRC_DIR)/bnb.c $(HOST_CSRC_DIR)/bnb.h
	@mkdir -p $(dir $@)
	$(HOST_CC) $(HOST_CFLAGS) -O3 -shared -I$(HOST_CSRC_DIR) $(HOST_CSRC_DIR)/bnb.c -lm -o $@

host-native: $(HOST_ILS_LIB) $(HOST_BNB_LIB)

# C self-tests of both under AddressSanitizer + UBSan (appended to make test-c).
HOST_ILS_SELFTEST := $(BUILD)/host/ils_selftest
HOST_SAN := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer

$(HOST_ILS_SELFTEST): $(HOST_CSRC_DIR)/test/ils_selftest.c $(HOST_CSRC_DIR)/ils.c $(HOST_CSRC_DIR)/ils.h
	@mkdir -p $(dir $@)
	$(HOST_CC) $(filter-out -fPIC,$(HOST_CFLAGS)) -O1 $(HOST_SAN) -I$(HOST_CSRC_DIR) \
	  $< $(HOST_CSRC_DIR)/ils.c -lm -o $@

HOST_BNB_SELFTEST := $(BUILD)/host/bnb_selftest

$(HOST_BNB_SELFTEST): $(HOST_CSRC_DIR)/test/bnb_selftest.c $(HOST_CSRC_DIR)/bnb.c $(HOST_CSRC_DIR)/bnb.h
	@mkdir -p $(dir $@)
	$(HOST_CC) $(filter-out -fPIC,$(HOST_CFLAGS)) -O1 $(HOST_SAN) -I$(HOST_CSRC_DIR) \
	  $< $(HOST_CSRC_DIR)/bnb.c -lm -o $@

.PHONY: host-selftest
host-selftest: $(HOST_ILS_SELFTEST) $(HOST_BNB_SELFTEST)
	$(HOST_ILS_SELFTEST)
	$(HOST_BNB_SELFTEST)

TEST_C_TARGETS += host-selftest
