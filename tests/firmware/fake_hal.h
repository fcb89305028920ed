/*
 * fake_hal.h - a test port of hal.h for the core's unit tests: scripted time,
 * a host on the UART (frames in, frames captured out), LIS3DH register models
 * on a fake I2C bus, and a crude tendon plant (encoder counts follow the
 * duty; the contact angle follows the tendon) so the controller closes a loop.
 */
#ifndef FAKE_HAL_H
#define FAKE_HAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "hal.h"

#define FAKE_RX_CAP 4096
#define FAKE_TX_CAP 65536
#define FAKE_MAX_FRAMES 2048

typedef struct {
    bool present;          /* answers its address */
    bool nack;             /* NACK every transfer */
    bool hang;             /* never finishes (the HAL then reports TIMEOUT after 5 ms) */
    uint8_t who_am_i;      /* 0x33 for a real LIS3DH */
    uint8_t regs[64];
    double scale_g;        /* magnitude of the reported acceleration (1.0 = gravity) */
    bool psi_override;     /* use psi_abs_deg instead of the plant */
    double psi_abs_deg;
    double noise_deg;      /* uniform noise on the angle, +- */
    uint32_t reads, writes;
} fake_accel_t;

typedef struct {
    double enc;            /* counts */
    bool stalled;
    double counts_per_ms;  /* at full duty */
    double rest_deg;       /* absolute angle at rest */
    double deg_per_mm;     /* contact angle per mm of tendon wound */
    bool enc_reversed;     /* the encoder counts backwards (A/B swapped) */
    bool leads_swapped;    /* the motor turns backwards (leads swapped) */
} fake_motor_t;

typedef struct {
    uint32_t ms;
    /* UART */
    uint8_t rx[FAKE_RX_CAP];
    size_t rx_head, rx_len;
    uint8_t tx[FAKE_TX_CAP];
    size_t tx_len;
    size_t tx_free_limit;  /* hal_uart_tx_free() never reports more than this */
    /* pins, PWM */
    bool pin[HAL_PIN_COUNT];
    uint16_t pwm[2];
    /* I2C */
    fake_accel_t accel[2]; /* 0x18, 0x19 */
    int i2c_state;         /* hal_i2c_status_t */
    int i2c_dev;           /* index of the addressed device, -1 none */
    uint32_t i2c_start_ms;
    const uint8_t *i2c_tx;
    size_t i2c_tx_len;
    uint8_t *i2c_rx;
    size_t i2c_rx_len;
    uint32_t i2c_starts;
    uint32_t i2c_recoveries;   /* what hal_i2c_recoveries() reports */
    /* plant */
    fake_motor_t motor[2];
    /* config storage */
    uint8_t cfg[1024];
    size_t cfg_len;
    bool cfg_present, store_fail;
    uint32_t store_stall_ms; /* the store stalls the core: the clock jumps (board: flash erase) */
    uint32_t stores;
    /* board */
    uint32_t reset_cause, capabilities;
    uint32_t kicks;
    uint32_t rng;
} fake_t;

extern fake_t fake;

typedef struct {
    uint8_t msg_id, seq, flags, len;
    uint8_t payload[256];
    uint32_t ms;           /* device time when it was sent */
} cap_frame_t;

/* Fresh fake (sensors present, plant at rest, no stored config), then app_init(). */
void fake_boot(void);
/* Reset the device only (keeps the stored config and the plant), like a reset. */
void fake_reboot(void);
/* Run n ticks of 1 ms: plant, then app_tick(). */
void fake_run(uint32_t n);
/* Signed duty the bridge applies to motor ch now (-1000..1000). */
int fake_duty(int ch);
/* Host side: send one frame. */
void fake_send(uint8_t msg_id, uint8_t seq, const uint8_t *payload, size_t len);
void fake_send_raw(const uint8_t *bytes, size_t len);
/* Decode everything the device sent since the last call into the capture list. */
size_t fake_collect(void);
extern cap_frame_t fake_frames[FAKE_MAX_FRAMES];
extern size_t fake_nframes;
void fake_clear_frames(void);
/* Last captured frame with this msg_id (NULL if none); count of them. */
const cap_frame_t *fake_last(uint8_t msg_id);
size_t fake_count(uint8_t msg_id);
/* Absolute contact angle the sensor of mechanism m reports (before noise). */
double fake_psi_abs(int m);

#endif /* FAKE_HAL_H */
