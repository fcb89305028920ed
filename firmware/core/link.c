/*
 * link.c - TX queue, reply cache, events, tiny formatter (see link.h).
 */
#include "link.h"

#include <stdarg.h>

#include "generated/manduca_proto.h"
#include "crc.h"
#include "hal.h"

void link_init(link_t *l)
{
    *l = (link_t){0};
}

static void copy_bytes(uint8_t *dst, const uint8_t *src, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        dst[i] = src[i];
    }
}

static bool queue_encoded(link_t *l, const uint8_t *buf, size_t len)
{
    if (len == 0u || l->count >= LINK_TXQ_SLOTS) {
        l->tx_overflow++;
        return false;
    }
    link_slot_t *s = &l->slot[(l->head + l->count) % LINK_TXQ_SLOTS];
    copy_bytes(s->buf, buf, len);
    s->len = (uint16_t)len;
    l->count++;
    link_drain(l);
    return true;
}

bool link_send(link_t *l, uint8_t msg_id, uint8_t seq, uint8_t flags, const uint8_t *payload, size_t len)
{
    if (l->count >= LINK_TXQ_SLOTS) {
        l->tx_overflow++;
        return false;
    }
    link_slot_t *s = &l->slot[(l->head + l->count) % LINK_TXQ_SLOTS];
    size_t n = frame_encode(msg_id, seq, flags, payload, len, s->buf, sizeof(s->buf));
    if (n == 0u) {
        l->tx_overflow++;
        return false;
    }
    s->len = (uint16_t)n;
    l->count++;
    link_drain(l);
    return true;
}

uint16_t link_request_tag(const uint8_t *payload, size_t len)
{
    uint8_t n = (uint8_t)len;
    return crc16_ccitt_false(crc16_ccitt_false(0xFFFFu, &n, 1u), payload, len);
}

void link_reply(link_t *l, uint8_t req_id, uint8_t seq, uint16_t tag, uint8_t msg_id, uint8_t flags,
                const uint8_t *payload, size_t len)
{
    size_t n = frame_encode(msg_id, seq, flags, payload, len, l->cache.buf, sizeof(l->cache.buf));
    l->cache.len = (uint16_t)n;
    l->cache_valid = n > 0u;
    l->cache_msg_id = req_id;
    l->cache_seq = seq;
    l->cache_tag = tag;
    queue_encoded(l, l->cache.buf, n);
}

bool link_resend_if_duplicate(link_t *l, uint8_t msg_id, uint8_t seq, uint16_t tag)
{
    if (!l->cache_valid || l->cache_msg_id != msg_id || l->cache_seq != seq || l->cache_tag != tag) {
        return false;
    }
    queue_encoded(l, l->cache.buf, l->cache.len);
    return true;
}

void link_forget(link_t *l)
{
    l->cache_valid = false;
}

void link_event(link_t *l, uint8_t msg_id, const uint8_t *payload, size_t len)
{
    link_send(l, msg_id, l->event_seq++, MANDUCA_FLAG_EVENT, payload, len);
}

bool link_send_now_or_skip(link_t *l, uint8_t msg_id, const uint8_t *payload, size_t len)
{
    uint8_t buf[FRAME_MAX_ENCODED];
    size_t n = frame_encode(msg_id, l->event_seq, MANDUCA_FLAG_EVENT, payload, len, buf, sizeof(buf));
    if (n == 0u || l->count > 0u || hal_uart_tx_free() < n || !hal_uart_write(buf, n)) {
        l->tx_overflow++;
        return false;
    }
    l->event_seq++;
    l->tx_frames++;
    return true;
}

void link_drain(link_t *l)
{
    for (uint8_t k = 0; k < LINK_TXQ_SLOTS && l->count > 0u; k++) {
        link_slot_t *s = &l->slot[l->head];
        if (hal_uart_tx_free() < s->len || !hal_uart_write(s->buf, s->len)) {
            return;
        }
        l->tx_frames++;
        l->head = (uint8_t)((l->head + 1u) % LINK_TXQ_SLOTS);
        l->count--;
    }
}

/* ------------------------------------------------------------------ formatter */

typedef struct {
    char *out;
    size_t cap, n;
} fmt_buf_t;

static void put_char(fmt_buf_t *b, char c)
{
    if (b->n + 1u < b->cap) {
        b->out[b->n++] = c;
    }
}

static void put_unsigned(fmt_buf_t *b, uint32_t v, uint32_t base)
{
    char tmp[10];
    int k = 0;
    do {
        uint32_t d = v % base;
        tmp[k++] = (char)(d < 10u ? '0' + d : 'a' + d - 10u);
        v /= base;
    } while (v != 0u && k < (int)sizeof(tmp));
    while (k > 0) {
        put_char(b, tmp[--k]);
    }
}

static void put_string(fmt_buf_t *b, const char *s)
{
    for (size_t i = 0; s != NULL && s[i] != '\0' && i < 200u; i++) {
        put_char(b, s[i]);
    }
}

static void put_conv(fmt_buf_t *b, char conv, va_list *ap)
{
    switch (conv) {
    case 'd': {
        int32_t v = va_arg(*ap, int32_t);
        if (v < 0) {
            put_char(b, '-');
            put_unsigned(b, (uint32_t)0 - (uint32_t)v, 10u);
        } else {
            put_unsigned(b, (uint32_t)v, 10u);
        }
        return;
    }
    case 'u': put_unsigned(b, va_arg(*ap, uint32_t), 10u); return;
    case 'x': put_unsigned(b, va_arg(*ap, uint32_t), 16u); return;
    case 's': put_string(b, va_arg(*ap, const char *)); return;
    case 'c': put_char(b, (char)va_arg(*ap, int)); return;
    case '%': put_char(b, '%'); return;
    default: put_char(b, '?'); return;
    }
}

size_t link_vformat(char *out, size_t cap, const char *fmt, va_list ap)
{
    fmt_buf_t b = {out, cap, 0u};
    va_list aq;
    va_copy(aq, ap);
    for (size_t i = 0; fmt[i] != '\0' && i < 200u; i++) {
        if (fmt[i] == '%' && fmt[i + 1] != '\0') {
            put_conv(&b, fmt[++i], &aq);
        } else {
            put_char(&b, fmt[i]);
        }
    }
    va_end(aq);
    if (cap > 0u) {
        out[b.n] = '\0';
    }
    return b.n;
}

size_t link_format(char *out, size_t cap, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    size_t n = link_vformat(out, cap, fmt, ap);
    va_end(ap);
    return n;
}
