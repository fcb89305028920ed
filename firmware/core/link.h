/*
 * link.h - the device side of the host link: a small queue of encoded frames
 * in front of the port's UART TX queue, the reply cache used for request
 * deduplication, events, and LOG lines with a tiny formatter (no printf).
 *
 * Replies and events go through the queue (LINK_TXQ_SLOTS frames) and are
 * moved into the UART queue as space frees up; a frame that finds the queue
 * full is dropped and counted (tx_overflow). Telemetry never queues: a sample
 * is sent only when the queue is empty and the UART has room for it, else it
 * is skipped and counted, and the stream_seq gap shows the host the loss.
 */
#ifndef MANDUCA_LINK_H
#define MANDUCA_LINK_H

#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "frame.h"

#define LINK_TXQ_SLOTS 6u
#define LINK_LOG_MAX   96u  /* longest LOG text we build (schema allows 200) */

typedef struct {
    uint16_t len;
    uint8_t buf[FRAME_MAX_ENCODED];
} link_slot_t;

typedef struct {
    link_slot_t slot[LINK_TXQ_SLOTS];
    uint8_t head, count;
    uint8_t event_seq;
    uint32_t tx_frames, tx_overflow;
    /* dedup: the last request (id, seq and a CRC of its length and payload) and its
     * encoded reply */
    bool cache_valid;
    uint8_t cache_msg_id, cache_seq;
    uint16_t cache_tag;
    link_slot_t cache;
} link_t;

void link_init(link_t *l);

/* Encode and queue a frame; false (counted) if the queue is full. */
bool link_send(link_t *l, uint8_t msg_id, uint8_t seq, uint8_t flags, const uint8_t *payload, size_t len);

/* A request's dedup tag: CRC-16 of its payload length and payload. */
uint16_t link_request_tag(const uint8_t *payload, size_t len);

/* Encode a reply to request (req_id, seq, tag), remember it for dedup, queue it. */
void link_reply(link_t *l, uint8_t req_id, uint8_t seq, uint16_t tag, uint8_t msg_id, uint8_t flags,
                const uint8_t *payload, size_t len);

/* True (and the cached reply queued again) if (msg_id, seq, tag) is the last request:
 * a resend. The same seq with another payload is a new request. */
bool link_resend_if_duplicate(link_t *l, uint8_t msg_id, uint8_t seq, uint16_t tag);

/* Forget the cached request (HELLO starts a session). */
void link_forget(link_t *l);

/* Event with its own sequence counter. */
void link_event(link_t *l, uint8_t msg_id, const uint8_t *payload, size_t len);

/* Telemetry: sent at once if the queue is empty and the UART has room, else skipped (counted). */
bool link_send_now_or_skip(link_t *l, uint8_t msg_id, const uint8_t *payload, size_t len);

/* Every tick: move queued frames into the UART as long as they fit. */
void link_drain(link_t *l);

/* Tiny formatter: %d %u %x %s %c %%; args are int32_t/uint32_t, const char *, int. */
size_t link_format(char *out, size_t cap, const char *fmt, ...);
size_t link_vformat(char *out, size_t cap, const char *fmt, va_list ap);

#endif /* MANDUCA_LINK_H */
