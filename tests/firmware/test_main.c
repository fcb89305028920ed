/*
 * test_main.c - runs every firmware unit test; prints "N passed, N failed"
 * and exits non-zero when a test failed.
 */
#include <stdio.h>
#include <string.h>

#include "th.h"

#define TESTS(X)                                          \
    X(test_lis3dh_configures_registers)                   \
    X(test_lis3dh_one_transfer_at_a_time_never_blocks)    \
    X(test_lis3dh_sample_scaling)                         \
    X(test_lis3dh_wrong_who_am_i)                         \
    X(test_lis3dh_missing_and_hung_bus)                   \
    X(test_lis3dh_single_glitch_tolerated)                \
    X(test_estimator_axes_and_angle)                      \
    X(test_estimator_atan2_accuracy)                      \
    X(test_estimator_filter_and_implausible)              \
    X(test_estimator_acceleration_gate)                   \
    X(test_estimator_gate_reference_from_calibration)     \
    X(test_implausible_data_raises_sensor_fault)          \
    X(test_hbridge_pins)                                  \
    X(test_link_format)                                   \
    X(test_hello_info)                                    \
    X(test_nack_bad_version)                              \
    X(test_nack_unknown_message)                          \
    X(test_status_reports_the_ports_i2c_recoveries)       \
    X(test_nack_bad_length)                               \
    X(test_config_ranges)                                 \
    X(test_nack_unknown_param)                            \
    X(test_app_set_param)                                 \
    X(test_cached_params_follow_the_config)               \
    X(test_nack_not_supported)                            \
    X(test_nack_not_calibrated)                           \
    X(test_nack_bad_state)                                \
    X(test_nack_busy)                                     \
    X(test_nack_fault_active_and_estop)                   \
    X(test_nack_calibration_failed)                       \
    X(test_nack_flash_error)                              \
    X(test_calibrate_rest_angles)                         \
    X(test_calibrate_right_after_boot)                    \
    X(test_calibrate_right_after_boot_missing_sensor)     \
    X(test_dedup)                                         \
    X(test_config_persist_and_crc_fallback)               \
    X(test_status_counters)                               \
    X(test_reset_cause_reported)                          \
    X(test_init_resets_all_state)                         \
    X(test_heartbeat_no_reply_feeds_watchdog)             \
    X(test_dedup_repeats_a_nack)                          \
    X(test_sensor_axes_change_needs_calibration)          \
    X(test_clean_crossing_and_hold)                       \
    X(test_behaviour0_relaxes_to_rest)                    \
    X(test_travel_never_exceeded)                         \
    X(test_shorter_travel_moves_the_hold)                 \
    X(test_hysteresis_chatter_no_flapping)                \
    X(test_noisy_crossing_single_transition)              \
    X(test_hold_corrects_drift)                           \
    X(test_sensor_dies_mid_transition)                    \
    X(test_sensor_fault_reported_per_mechanism)           \
    X(test_stall)                                         \
    X(test_transition_timeout)                            \
    X(test_transition_timeout_one_mechanism)              \
    X(test_save_config_keeps_the_hold)                    \
    X(test_save_config_stall_is_not_silence)              \
    X(test_link_watchdog_mid_gait)                        \
    X(test_watchdog_not_armed_before_first_frame)         \
    X(test_gait_cycles)                                   \
    X(test_gait_stop_ends_at_next_state)                  \
    X(test_gait_estop_at_once)                            \
    X(test_stop_transition_holds)                         \
    X(test_directional_friction_strokes)                  \
    X(test_open_loop_fallback)                            \
    X(test_motor_duty_limit_and_slew)                     \
    X(test_telemetry_rate_and_skip)                       \
    X(test_fuzz_dispatch_invariants)                      \
    X(test_runaway_encoder_reversed)                      \
    X(test_runaway_motor_reversed)                        \
    X(test_runaway_position_window)                       \
    X(test_stall_at_low_duty)                             \
    X(test_homing_after_reset_mid_stroke)                 \
    X(test_homing_fails_when_the_angle_never_rises)       \
    X(test_nack_cannot_home)                              \
    X(test_jog)                                           \
    X(test_wiring_config_params)

#define DECLARE(name) void name(void);
TESTS(DECLARE)

typedef struct {
    const char *name;
    test_fn fn;
} test_entry_t;

#define ENTRY(name) {#name, name},
static const test_entry_t k_tests[] = {TESTS(ENTRY)};

int main(int argc, char **argv)
{
    int passed = 0, failed = 0;
    for (size_t i = 0; i < sizeof(k_tests) / sizeof(k_tests[0]); i++) {
        if (argc > 1 && strstr(k_tests[i].name, argv[1]) == NULL) {
            continue;
        }
        th_failures_in_test = 0;
        k_tests[i].fn();
        if (th_failures_in_test == 0) {
            passed++;
            printf("ok   %s\n", k_tests[i].name);
        } else {
            failed++;
            printf("FAIL %s (%d checks)\n", k_tests[i].name, th_failures_in_test);
        }
    }
    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
