/*
 * lis3dh.h - ST LIS3DH 3-axis accelerometer on I2C, register level (datasheet
 * DocID17530 rev 2), driven as a non-blocking state machine over the async
 * hal_i2c_start()/hal_i2c_poll(). Several sensors share one bus: lis3dh_bus_step()
 * runs at most one transfer at a time and gives the bus to the sensors in turn.
 *
 * Configuration written at probe: CTRL_REG1 = 0x77 (ODR 400 Hz, normal power,
 * X/Y/Z enabled), CTRL_REG2 = 0 (high-pass off), CTRL_REG3 = 0 (no interrupt
 * pins), CTRL_REG4 = 0x88 (BDU = 1, FS = +-2 g, HR = 1: 12-bit, 1 mg/digit), then
 * read back and compared. Samples are read as one 7-byte auto-increment read
 * from STATUS_REG (0x27 | 0x80): STATUS, OUT_X_L, OUT_X_H, .., OUT_Z_H. The
 * data are 12-bit left-justified two's complement, so mg = (int16_t)raw >> 4.
 *
 * Faults (lis3dh_fault_t): LIS3DH_ERR_FAULT_LIMIT consecutive NACKs or
 * timeouts, a WHO_AM_I other than 0x33, a configuration that does not read
 * back, or no new sample (STATUS.ZYXDA) for LIS3DH_STALE_MS. A faulted sensor
 * is probed again every LIS3DH_RETRY_MS and becomes OK once it answers
 * correctly; the core decides what a fault means (it latches a sensor fault).
 */
#ifndef MANDUCA_LIS3DH_H
#define MANDUCA_LIS3DH_H

#include <stdbool.h>
#include <stdint.h>

#define LIS3DH_ADDR_SA0_LOW    0x18u /* SDO/SA0 pin low */
#define LIS3DH_ADDR_SA0_HIGH   0x19u /* SDO/SA0 pin high */

#define LIS3DH_REG_WHO_AM_I    0x0Fu
#define LIS3DH_WHO_AM_I_VALUE  0x33u
#define LIS3DH_REG_CTRL_REG1   0x20u
#define LIS3DH_REG_CTRL_REG2   0x21u
#define LIS3DH_REG_CTRL_REG3   0x22u
#define LIS3DH_REG_CTRL_REG4   0x23u
#define LIS3DH_REG_STATUS      0x27u
#define LIS3DH_REG_OUT_X_L     0x28u
#define LIS3DH_AUTO_INCREMENT  0x80u /* MSB of the sub-address */

#define LIS3DH_CTRL1_ODR_400HZ 0x70u /* ODR[3:0] = 0111 */
#define LIS3DH_CTRL1_XYZ_EN    0x07u
#define LIS3DH_CTRL4_BDU       0x80u
#define LIS3DH_CTRL4_FS_2G     0x00u
#define LIS3DH_CTRL4_HR        0x08u
#define LIS3DH_STATUS_ZYXDA    0x08u

#define LIS3DH_SAMPLE_PERIOD_MS 2u   /* poll STATUS+data at 500 Hz (ODR is 400 Hz) */
#define LIS3DH_STALE_MS         50u  /* no new sample for this long = fault */
#define LIS3DH_RETRY_MS         100u /* re-probe a faulted sensor */
#define LIS3DH_XFER_TIMEOUT_MS  10u  /* a transfer the HAL never finishes = timeout */
#define LIS3DH_ERR_FAULT_LIMIT  3u   /* consecutive failed transfers = fault */

typedef enum {
    LIS3DH_FAULT_NONE = 0,
    LIS3DH_FAULT_NACK,      /* address or byte not acknowledged */
    LIS3DH_FAULT_TIMEOUT,   /* bus did not finish */
    LIS3DH_FAULT_WHO_AM_I,  /* another chip (or none) answered */
    LIS3DH_FAULT_CONFIG,    /* control registers did not read back */
    LIS3DH_FAULT_STALE,     /* no new data */
} lis3dh_fault_t;

typedef enum {
    LIS3DH_ST_PROBE = 0, LIS3DH_ST_CONFIGURE, LIS3DH_ST_VERIFY, LIS3DH_ST_RUN, LIS3DH_ST_RETRY_WAIT,
} lis3dh_state_t;

typedef struct {
    uint8_t addr;
    lis3dh_state_t state;
    lis3dh_fault_t fault;     /* LIS3DH_FAULT_NONE while the sensor works */
    uint8_t errors;           /* consecutive failed transfers */
    uint8_t who_am_i;         /* last WHO_AM_I read (for the fault report) */
    bool ready;               /* probed and configured, samples flowing */
    bool have_sample;         /* a new sample waits in sample_mg */
    int16_t sample_mg[3];     /* x, y, z in mg */
    uint32_t next_ms;         /* when this sensor next wants the bus */
    uint32_t last_sample_ms;  /* last new sample (for staleness) */
    uint8_t tx[5];
    uint8_t rx[7];
} lis3dh_t;

typedef struct {
    lis3dh_t *dev;            /* sensors on the bus */
    uint8_t count;
    int8_t owner;             /* index of the sensor whose transfer is in flight, -1 none */
    uint8_t next;             /* round-robin start */
    uint32_t started_ms;      /* start of the transfer in flight */
    uint32_t xfers, errors;   /* statistics */
} lis3dh_bus_t;

/* Reset one sensor's state (it will be probed on the next bus step). */
void lis3dh_init(lis3dh_t *s, uint8_t addr, uint32_t now_ms);

/* Attach count sensors to the bus; nothing is started. */
void lis3dh_bus_init(lis3dh_bus_t *bus, lis3dh_t *devs, uint8_t count);

/* Once per tick: finish the transfer in flight (if it ended) and start the next one due. */
void lis3dh_bus_step(lis3dh_bus_t *bus, uint32_t now_ms);

/* The core was stalled until now_ms (a flash store): a sample that is late, or a
 * transfer that ran long, is not the sensors' fault. Restarts their clocks. */
void lis3dh_bus_resume(lis3dh_bus_t *bus, uint32_t now_ms);

/* Take the newest sample (mg) if one arrived since the last call. */
bool lis3dh_take_sample(lis3dh_t *s, int16_t out_mg[3]);

/* Text name of a fault, for LOG lines. */
const char *lis3dh_fault_name(lis3dh_fault_t f);

#endif /* MANDUCA_LIS3DH_H */
