/*
 * sim_selftest.c - the emulator's C self-test (make sim-selftest, part of make test-c).
 *
 * Built with AddressSanitizer and UBSan together with the real firmware, the sim
 * port and the plant, it drives the firmware with frames built by the firmware's own
 * generated encoders (HELLO, CLEAR_FAULT, CALIBRATE, SET_STATE, HEARTBEAT) and checks
 * the plant's answers: inching moves +x, the same seed repeats bit for bit, a
 * brownout resets the MCU, directional friction and a quasi-static body run clean,
 * and bad API arguments are refused. Prints "N passed, M failed".
 */
#include <stdio.h>
#include <string.h>

#include "frame.h"
#include "manduca_proto.h"
#include "sim_api.h"

static int s_pass, s_fail;
static uint8_t s_seq;
static frame_decoder_t s_dec;
static int s_dones, s_nacks, s_cal_ok;

static void check(int ok, const char *what)
{
    if (ok) s_pass++;
    else { s_fail++; printf("FAIL: %s\n", what); }
}

static void send(uint8_t id, const uint8_t *payload, size_t n)
{
    uint8_t out[FRAME_MAX_ENCODED];
    size_t k = frame_encode(id, ++s_seq, 0, payload, n, out, sizeof out);
    sim_host_write(out, k);
}

static void drain(void)
{
    uint8_t buf[4096];
    size_t n;
    frame_t f;
    while ((n = sim_host_read(buf, sizeof buf)) > 0)
        for (size_t i = 0; i < n; i++) {
            if (!frame_decoder_feed(&s_dec, buf[i], &f)) continue;
            if (f.msg_id == MSG_NACK) s_nacks++;
            if (f.msg_id == MSG_TRANSITION_DONE) s_dones++;
            if (f.msg_id == MSG_CALIBRATION_DONE && f.len > 0 && f.payload[0] == RESULT_OK) s_cal_ok++;
        }
}

/* run ms ticks with a heartbeat every 100 ms, as a host would */
static void run(uint32_t ms)
{
    for (uint32_t t = 0; t < ms; t += 100) {
        send(MSG_HEARTBEAT, NULL, 0);
        sim_run(ms - t < 100 ? ms - t : 100);
        drain();
    }
}

static void set_state(int rear, int front)
{
    msg_set_state_t m = {0};
    m.behaviour_count = 2;
    m.behaviour[0] = (uint8_t)rear;
    m.behaviour[1] = (uint8_t)front;
    uint8_t pl[16];
    int n = msg_set_state_encode(&m, pl, sizeof pl);
    send(MSG_SET_STATE, pl, (size_t)n);
}

static void boot(const sim_params_t *p, uint64_t seed)
{
    frame_decoder_init(&s_dec);
    s_dones = s_nacks = s_cal_ok = 0;
    check(sim_init(p, seed) == SIM_OK, "sim_init accepts the parameters");
    msg_hello_t h = {MANDUCA_PROTO_VERSION, MANDUCA_SCHEMA_HASH};
    uint8_t pl[16];
    int n = msg_hello_encode(&h, pl, sizeof pl);
    send(MSG_HELLO, pl, (size_t)n);
    run(300);
    send(MSG_CLEAR_FAULT, NULL, 0);
    send(MSG_CALIBRATE, NULL, 0);
    run(3000); /* the first CALIBRATE after a reset homes both tendons first (~1.9 s) */
    check(s_cal_ok == 1, "the firmware calibrates in the plant");
}

/* one transition: SET_STATE, wait for its TRANSITION_DONE (at most 5 s), dwell 200 ms */
static void transition(int rear, int front)
{
    int before = s_dones;
    set_state(rear, front);
    for (int t = 0; t < 50 && s_dones == before; t++) run(100);
    run(200);
}

/* inching S_I1 for `cycles`; returns the robot's x */
static double inch(int cycles)
{
    static const int st[3][2] = {{1, 1}, {0, 1}, {1, 0}};
    transition(1, 0);
    for (int c = 0; c < cycles; c++)
        for (int i = 0; i < 3; i++) transition(st[i][0], st[i][1]);
    sim_truth_t t;
    sim_truth(&t);
    return t.x_mm;
}

int main(void)
{
    sim_params_t p;
    sim_default_params(&p);
    check(sim_params_size() == sizeof(sim_params_t) && sim_truth_size() == sizeof(sim_truth_t), "sizes");
    boot(&p, 7);
    double x1 = inch(4);
    check(x1 > 2.0, "virtual grip inching moves the robot forward");
    check(s_dones >= 13 && s_nacks == 0, "every transition done, none refused");
    boot(&p, 7);
    check(inch(4) == x1, "the same seed and bytes repeat bit for bit");

    sim_truth_t t;
    check(sim_inject(SIM_INJ_BROWNOUT, -1, 0.0) == SIM_OK, "brownout accepted");
    sim_run(10);
    sim_truth(&t);
    check((t.faults & SIM_FAULT_BROWNOUT) && t.duty[0] == 0.0, "held in reset, bridge off");
    run(500);
    sim_truth(&t);
    check(t.resets == 1 && t.reset_cause == 2u && t.device_t_s < t.t_s, "brownout resets the MCU");

    sim_params_t df = p;
    df.mech_type[0] = df.mech_type[1] = SIM_MECH_DIRECTIONAL_FRICTION;
    df.preferred_dir[1] = 1;
    df.tendon_travel_mm[0] = df.tendon_travel_mm[1] = 4.0;
    df.body_relax_ms = 0.0;
    boot(&df, 3);
    check(inch(3) > 5.0, "non-symmetric directional friction moves forward");

    sim_params_t bad = p;
    bad.d_mm = -1.0;
    check(sim_init(&bad, 1) == SIM_E_ARG, "negative d refused");
    check(sim_inject(SIM_INJ_ENCODER_LOSS, 0, 2.0) == SIM_E_ARG, "loss > 1 refused");
    check(sim_inject(SIM_INJ_ACCEL_NACK, 5, 0.0) == SIM_E_ARG, "no mechanism 6");
    check(sim_set_supply(-3.0) == SIM_E_ARG, "negative supply refused");
    check(sim_set_surface(9, p.mu, 0.5) == SIM_E_ARG, "unknown surface refused");
    check(sim_set_param(CFG_PSI_STAR, 1, 500.0f) == SIM_E_PARAM, "the firmware refuses psi* = 500");
    check(sim_host_write(NULL, 5) == 0 && sim_truth(NULL) == SIM_E_ARG, "NULL buffers refused");

    printf("%d passed, %d failed\n", s_pass, s_fail);
    return s_fail ? 1 : 0;
}
