/*
 * test_frame.c - C unit tests of the frame codec (frame.c, crc.c) and of the
 * generated message codec. Golden vectors and the cross-language round trip are
 * in tests/protocol/test_c_codec.py (through build/protocol/libmanduca_proto.so).
 * Prints one line per failure and a closing "N passed, N failed".
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "crc.h"
#include "frame.h"
#include "generated/manduca_proto.h"

static int passed, failed;

#define CHECK(cond) check((cond), #cond, __LINE__)

static void check(int ok, const char *what, int line)
{
    if (ok) { passed++; return; }
    failed++;
    printf("FAIL line %d: %s\n", line, what);
}

static uint32_t rng = 12345u;
static uint8_t rnd(void)
{
    rng = rng * 1103515245u + 12345u;
    return (uint8_t)(rng >> 16);
}

/* ---------------------------------------------------------------- CRC */

static uint16_t crc16_bitwise(const uint8_t *p, size_t n)
{
    uint16_t c = 0xFFFF;
    for (size_t i = 0; i < n; i++) {
        c ^= (uint16_t)(p[i] << 8);
        for (int b = 0; b < 8; b++) c = (uint16_t)((c & 0x8000u) ? ((unsigned)c << 1) ^ 0x1021u : (unsigned)c << 1);
    }
    return c;
}

static uint32_t crc32_bitwise(const uint8_t *p, size_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; i++) {
        c ^= p[i];
        for (int b = 0; b < 8; b++) c = (c & 1u) ? (c >> 1) ^ 0xEDB88320u : c >> 1;
    }
    return ~c;
}

static void test_crc(void)
{
    const uint8_t *s = (const uint8_t *)"123456789";
    CHECK(crc16_ccitt_false(0xFFFF, s, 9) == 0x29B1);
    CHECK(crc32_ieee(0, s, 9) == 0xCBF43926u);
    CHECK(crc16_ccitt_false(crc16_ccitt_false(0xFFFF, s, 4), s + 4, 5) == 0x29B1);
    CHECK(crc32_ieee(crc32_ieee(0, s, 4), s + 4, 5) == 0xCBF43926u);
    CHECK(crc16_ccitt_false(0xFFFF, s, 0) == 0xFFFF);
    uint8_t buf[512];
    int same = 1;
    for (size_t n = 0; n < sizeof buf; n += 7) {
        for (size_t i = 0; i < n; i++) buf[i] = rnd();
        same &= crc16_ccitt_false(0xFFFF, buf, n) == crc16_bitwise(buf, n);
        same &= crc32_ieee(0, buf, n) == crc32_bitwise(buf, n);
    }
    CHECK(same);
}

/* ---------------------------------------------------------------- COBS */

static void test_cobs_edges(void)
{
    uint8_t in[300] = { 0 }, out[310];
    CHECK(cobs_encode(in, 0, out, sizeof out) == 1 && out[0] == 1);
    in[0] = 0;
    CHECK(cobs_encode(in, 1, out, sizeof out) == 2 && out[0] == 1 && out[1] == 1);
    memset(in, 0x11, 255);
    CHECK(cobs_encode(in, 254, out, sizeof out) == 255 && out[0] == 0xFF);
    CHECK(cobs_encode(in, 255, out, sizeof out) == 257 && out[255] == 2);
    CHECK(cobs_encode(in, 253, out, sizeof out) == 254 && out[0] == 0xFE);
    CHECK(cobs_encode(in, 253, out, 253) == 0);
    uint8_t bad1[] = { 0x03, 0x11 }, bad2[] = { 0x02, 0x00 }, bad3[] = { 0x05 };
    uint8_t ok1[] = { 0x01, 0x01 }, ok2[] = { 0x01 };
    CHECK(cobs_decode_in_place(bad1, sizeof bad1) == -1);
    CHECK(cobs_decode_in_place(bad2, sizeof bad2) == -1);
    CHECK(cobs_decode_in_place(bad3, sizeof bad3) == -1);
    CHECK(cobs_decode_in_place(ok1, sizeof ok1) == 1 && ok1[0] == 0);
    CHECK(cobs_decode_in_place(ok2, sizeof ok2) == 0);
}

static void test_cobs_round_trip(void)
{
    uint8_t in[300], enc[310];
    int ok = 1;
    for (size_t n = 0; n <= sizeof in; n++) {
        for (size_t i = 0; i < n; i++) in[i] = (rnd() & 3) ? rnd() : 0;
        size_t e = cobs_encode(in, n, enc, sizeof enc);
        ok &= e > 0 && memchr(enc, 0, e) == NULL;
        ok &= cobs_decode_in_place(enc, e) == (int)n && memcmp(enc, in, n) == 0;
    }
    CHECK(ok);
}

/* ---------------------------------------------------------------- frames */

static int feed_all(frame_decoder_t *d, const uint8_t *p, size_t n, frame_t *last)
{
    int frames = 0;
    for (size_t i = 0; i < n; i++)
        if (frame_decoder_feed(d, p[i], last)) frames++;
    return frames;
}

static void test_frame_round_trip(void)
{
    uint8_t payload[MANDUCA_MAX_PAYLOAD], wire[FRAME_MAX_ENCODED];
    frame_decoder_t d;
    frame_decoder_init(&d);
    int ok = 1;
    for (size_t len = 0; len <= MANDUCA_MAX_PAYLOAD; len++) {
        for (size_t i = 0; i < len; i++) payload[i] = rnd();
        size_t n = frame_encode(0x63, (uint8_t)len, 0x02, payload, len, wire, sizeof wire);
        frame_t f;
        ok &= n == len + 8 + 0 && wire[n - 1] == 0 && memchr(wire, 0, n - 1) == NULL;
        ok &= feed_all(&d, wire, n, &f) == 1;
        ok &= f.version == MANDUCA_PROTO_VERSION && f.msg_id == 0x63 && f.seq == (uint8_t)len;
        ok &= f.flags == 0x02 && f.len == len && memcmp(f.payload, payload, len) == 0;
    }
    CHECK(ok);
    CHECK(d.cnt.ok == MANDUCA_MAX_PAYLOAD + 1 && d.cnt.crc_errors == 0 && d.cnt.cobs_errors == 0);
}

static void test_frame_encode_bounds(void)
{
    uint8_t payload[MANDUCA_MAX_PAYLOAD + 1], wire[FRAME_MAX_ENCODED + 8];
    memset(payload, 0x5A, sizeof payload);
    CHECK(frame_encode(1, 0, 0, payload, MANDUCA_MAX_PAYLOAD, wire, sizeof wire) == FRAME_MAX_ENCODED);
    CHECK(frame_encode(1, 0, 0, payload, MANDUCA_MAX_PAYLOAD + 1, wire, sizeof wire) == 0);
    CHECK(frame_encode(1, 0, 0, NULL, 3, wire, sizeof wire) == 0);
    CHECK(frame_encode(1, 0, 0, NULL, 0, wire, sizeof wire) == 8);
    int ok = 1;
    for (size_t cap = 0; cap < 18; cap++) {   /* a 10-byte payload needs 18 */
        memset(wire, 0xEE, sizeof wire);
        ok &= frame_encode(1, 0, 0, payload, 10, wire, cap) == 0;
        ok &= wire[cap] == 0xEE;   /* nothing written past cap */
    }
    CHECK(ok);
    CHECK(frame_encode(1, 0, 0, payload, 10, wire, 18) == 18);
}

static size_t good_frame(uint8_t *wire, uint8_t seq)
{
    uint8_t payload[4] = { 7, 0, 0, 0 };
    return frame_encode(MSG_PING, seq, 0, payload, sizeof payload, wire, FRAME_MAX_ENCODED);
}

static void test_decoder_bad_input(void)
{
    frame_decoder_t d;
    frame_t f;
    uint8_t wire[FRAME_MAX_ENCODED], junk[600];
    frame_decoder_init(&d);
    size_t n = good_frame(wire, 1);

    memset(junk, 0x42, sizeof junk);
    CHECK(feed_all(&d, junk, 300, &f) == 0 && frame_decoder_feed(&d, 0, &f) == false);
    CHECK(d.cnt.oversize == 1 && feed_all(&d, wire, n, &f) == 1 && f.seq == 1);

    uint8_t zeros[5] = { 0 };
    CHECK(feed_all(&d, zeros, sizeof zeros, &f) == 0);   /* idle fill is not an error */
    CHECK(d.cnt.crc_errors == 0 && d.cnt.cobs_errors == 0 && d.cnt.oversize == 1);

    uint8_t runt[] = { 0x03, 0x01, 0x02, 0x00 };
    CHECK(feed_all(&d, runt, sizeof runt, &f) == 0 && d.cnt.crc_errors == 1);
    uint8_t badcobs[] = { 0x09, 0x01, 0x02, 0x00 };
    CHECK(feed_all(&d, badcobs, sizeof badcobs, &f) == 0 && d.cnt.cobs_errors == 1);

    int flips_dropped = 1;
    for (size_t bit = 0; bit < (n - 1) * 8; bit++) {
        uint8_t copy[FRAME_MAX_ENCODED];
        memcpy(copy, wire, n);
        copy[bit / 8] ^= (uint8_t)(1u << (bit % 8));
        /* a flip may create a 0x00, splitting the frame: never a good frame */
        flips_dropped &= feed_all(&d, copy, n, &f) == 0;
        frame_decoder_feed(&d, 0, &f);
    }
    CHECK(flips_dropped);

    uint32_t ok_before = d.cnt.ok;
    for (size_t i = 0; i < sizeof junk; i++) junk[i] = rnd();
    feed_all(&d, junk, sizeof junk, &f);
    frame_decoder_feed(&d, 0, &f);
    CHECK(feed_all(&d, wire, n, &f) == 1 && f.msg_id == MSG_PING);
    CHECK(d.cnt.ok >= ok_before + 1);

    uint8_t two[2 * FRAME_MAX_ENCODED];
    size_t a = good_frame(two, 5);
    size_t b = good_frame(two + a - 1, 6);   /* second frame overwrites the first's 0x00 */
    CHECK(feed_all(&d, two, a - 1 + b, &f) == 0);
    CHECK(feed_all(&d, wire, n, &f) == 1);
}

/* ---------------------------------------------------------------- generated code */

static void test_generated_tables(void)
{
    CHECK(MANDUCA_MAX_PAYLOAD == 240 && FRAME_MAX_DECODED == 246 && FRAME_MAX_ENCODED == 248);
    CHECK(CFG_PARAM_COUNT == 15 && cfg_param_find(CFG_PSI_STAR) != NULL);
    CHECK(cfg_param_find(CFG_PSI_STAR)->def == 10.0f && cfg_param_find(0) == NULL);
    CHECK(cfg_param_find(CFG_WATCHDOG_MS)->global == 1 && cfg_param_find(CFG_MECH_TYPE)->global == 0);
    const msg_desc_t *h = msg_desc(MSG_HELLO);
    CHECK(h != NULL && h->h2d == 1 && h->reply_id == MSG_INFO && h->min_len == 5 && h->max_len == 5);
    CHECK(msg_desc(MSG_HEARTBEAT)->reply_id == 0 && msg_desc(0x00) == NULL && msg_desc(0xFF) == NULL);
    CHECK(msg_desc(MSG_LOG)->max_len == 206 && msg_desc(MSG_TELEMETRY)->max_len == 56);
    int all = 1;
    for (size_t i = 0; i < MSG_COUNT; i++) all &= msg_desc(msg_descs[i].id) == &msg_descs[i];
    CHECK(all);
}

static void test_generated_round_trip(void)
{
    int ok = 1;
    for (size_t k = 0; k < MSG_COUNT; k++) {
        uint8_t id = msg_descs[k].id, payload[MANDUCA_MAX_PAYLOAD];
        msg_any_t a, b;
        memset(&a, 0, sizeof a);
        int n = msg_encode_any(id, &a, payload, sizeof payload);
        ok &= n == msg_descs[k].min_len;
        ok &= msg_decode_any(id, &b, payload, (size_t)n) == 0;
        ok &= msg_struct_size(id) == 0 || memcmp(&a, &b, msg_struct_size(id)) == 0;
        ok &= n == 0 || msg_decode_any(id, &b, payload, (size_t)n - 1) == -1;
        ok &= msg_decode_any(id, &b, payload, (size_t)n + 1) == -1;
        ok &= n == 0 || msg_encode_any(id, &a, payload, (size_t)n - 1) == -1;
    }
    CHECK(ok);
    CHECK(msg_encode_any(0xEE, NULL, NULL, 0) == -1 && msg_decode_any(0xEE, NULL, NULL, 0) == -1);
}

static void test_generated_fields(void)
{
    msg_telemetry_t t, t2;
    uint8_t p[MANDUCA_MAX_PAYLOAD];
    memset(&t, 0, sizeof t);
    t.t_us = 0x01020304u; t.stream_seq = 0xBEEF; t.state = 2; t.mech_count = 2;
    t.mech[0].psi_cdeg = -1234; t.mech[0].duty_permille = 1000; t.mech[0].encoder = -40000;
    t.mech[1].psi_cdeg = 32767; t.mech[1].duty_permille = -1000; t.mech[1].current_ma = -5;
    int n = msg_telemetry_encode(&t, p, sizeof p);
    CHECK(n == 8 + 2 * 12 && p[0] == 0x04 && p[3] == 0x01 && p[4] == 0xEF && p[7] == 2);
    CHECK(msg_telemetry_decode(&t2, p, (size_t)n) == 0 && memcmp(&t, &t2, sizeof t) == 0);
    CHECK(msg_telemetry_check(&t) == MSG_FIELD_NONE);
    t.mech[1].duty_permille = -1001;
    CHECK(msg_telemetry_check(&t) == 3);
    t.mech_count = 5;
    CHECK(msg_telemetry_encode(&t, p, sizeof p) == -1);
    p[7] = 5;
    CHECK(msg_telemetry_decode(&t2, p, (size_t)n) == -1);

    msg_get_config_t g = { CFG_PSI_STAR, 4 };
    CHECK(msg_get_config_check(&g) == MSG_FIELD_NONE);
    g.mech = 5;
    CHECK(msg_get_config_check(&g) == 1);
    msg_run_gait_t r;
    memset(&r, 0, sizeof r);
    r.dwell_ms = 10001;
    CHECK(msg_run_gait_check(&r) == 2);

    msg_log_t l, l2;
    memset(&l, 'a', sizeof l);   /* text not NUL-terminated within max + 1 */
    CHECK(msg_log_encode(&l, p, sizeof p) == -1);
    l.text[200] = '\0';
    n = msg_log_encode(&l, p, sizeof p);
    CHECK(n == 206 && msg_log_decode(&l2, p, (size_t)n) == 0 && strcmp(l2.text, l.text) == 0);
    p[10] = 0;   /* a NUL inside the string */
    CHECK(msg_log_decode(&l2, p, (size_t)n) == -1);

    msg_set_config_t s = { CFG_PSI_STAR, 1, 12.5f }, s2;
    n = msg_set_config_encode(&s, p, sizeof p);
    CHECK(n == 6 && p[2] == 0x00 && p[5] == 0x41);   /* 12.5f = 0x41480000 */
    CHECK(msg_set_config_decode(&s2, p, 6) == 0 && s2.value == 12.5f);
}

int main(void)
{
    test_crc();
    test_cobs_edges();
    test_cobs_round_trip();
    test_frame_round_trip();
    test_frame_encode_bounds();
    test_decoder_bad_input();
    test_generated_tables();
    test_generated_round_trip();
    test_generated_fields();
    printf("protocol C tests: %d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
