/*
 * motor.h - one tendon motor: position control on encoder counts with a duty
 * limit and a slew limit, an open-loop fallback bounded by time when the
 * mechanism has no encoder, and stall detection.
 *
 * Units: positions are encoder counts since calibration (CALIBRATE zeroes
 * them), + = tendon wound. MOTOR_COUNTS_PER_MM converts tendon_travel (mm):
 *   counts/mm = (encoder counts per motor turn, after x4 decoding) x gear ratio
 *               / (2 pi x pulley radius in mm)
 * The default, 200 counts/mm, is the emulator's drive (hil_sim/csrc/plant.c):
 * RE10 + GP 10 A 256:1, 16 counts per motor turn, pulley radius 3.26 mm:
 * 16 x 256 = 4096 counts per pulley turn over 2 pi x 3.2595 mm = 20.48 mm of
 * tendon. A lab with another gearhead, encoder or pulley computes its own figure
 * and changes it here (or builds with -DMOTOR_COUNTS_PER_MM=N). It is a build
 * constant, not a config parameter: MOTOR_POS_TOL, MOTOR_KP_PERMILLE and
 * MOTOR_STALL_PROGRESS below are in counts tuned at 200 counts/mm (0.1 mm,
 * 5 permille per 5 um, 20 um), so a figure far from 200 wants them re-tuned too.
 * The emulator's plant parameters (gear_ratio, encoder_cpr, pulley_r_mm) must
 * give the same figure (tests/firmware/test_core_unit.py checks it).
 *
 * Position law (has_encoder = 1): err = target - pos; |err| <= MOTOR_POS_TOL
 * brakes (duty 0); otherwise duty = sign(err) * clamp(MOTOR_KP * |err|,
 * MOTOR_MIN_DUTY, duty_limit). Open loop (has_encoder = 0): duty =
 * sign(err) * duty_limit until the position estimate is within tolerance; the
 * estimate moves travel/open_loop_ms counts per ms at full duty_limit, in
 * proportion to the duty, so a full stroke lasts open_loop_ms.
 * Slew: |duty| grows by at most MOTOR_SLEW per ms; it drops at once (a stop is
 * never delayed) and a reversal passes through zero.
 * Stall (encoder only): |duty| above the dead band (MOTOR_DEAD_BAND, 10 %)
 * while the encoder moves less than MOTOR_STALL_PROGRESS counts for stall_ms.
 * Every duty the position law commands (>= MOTOR_MIN_DUTY) is above it, so a
 * motor held at 15-20 % against a jam faults like one at full duty.
 * Runaway (encoder only; latched until motor_goto/motor_drive/motor_off):
 *  - direction: while |duty| is above the dead band, the position moves
 *    MOTOR_RUNAWAY_COUNTS against the duty's sign (from the furthest point it
 *    reached the right way): a reversed encoder or swapped motor leads. At full
 *    duty that is ~40-60 ms after the start, well inside 100 ms;
 *  - window: once the zero is known (motor_window), a motor outside
 *    [-MOTOR_RUNAWAY_MARGIN, travel + MOTOR_RUNAWAY_MARGIN] driven further out
 *    (one driven back in, after a shorter tendon_travel, is not).
 * Direction: enc_sign multiplies the raw count (position = enc_sign x (raw -
 * offset)), polarity the duty written to the bridge; both +-1 (config
 * encoder_sign, motor_polarity), so duty and position keep "+ winds".
 */
#ifndef MANDUCA_MOTOR_H
#define MANDUCA_MOTOR_H

#include <stdbool.h>
#include <stdint.h>

#ifndef MOTOR_COUNTS_PER_MM
#define MOTOR_COUNTS_PER_MM   200   /* see above: GP 10 A 256:1, 16 counts/turn, r 3.26 mm */
#endif
#define MOTOR_POS_TOL         20    /* counts (0.1 mm) */
#define MOTOR_KP_PERMILLE     5     /* per mille of duty per count of error */
#define MOTOR_MIN_DUTY        150   /* per mille: below this a geared RE10 does not turn */
#define MOTOR_SLEW            20    /* per mille per ms: 0 -> 90 % in 45 ms */
#define MOTOR_DEAD_BAND       100   /* per mille: at or below it the bridge + gearhead do not turn
                                       (schema stall_ms doc); stall and runaway look above it */
#define MOTOR_STALL_PROGRESS  4     /* counts */
#define MOTOR_RUNAWAY_COUNTS  100   /* counts (0.5 mm) against the duty: runaway */
#define MOTOR_RUNAWAY_MARGIN  200   /* counts (1 mm) beyond [0, travel]: runaway */

typedef struct {
    int16_t duty_limit;   /* per mille */
    bool has_encoder;
    uint32_t open_loop_ms;
    int32_t travel;       /* counts */
    uint32_t stall_ms;
    int8_t enc_sign;      /* +1 / -1: config encoder_sign */
    int8_t polarity;      /* +1 / -1: config motor_polarity */
} motor_params_t;

typedef enum { MOTOR_OFF = 0, MOTOR_POSITION, MOTOR_DUTY } motor_mode_t;

typedef struct {
    uint8_t ch;
    motor_mode_t mode;
    bool coast;            /* when OFF: coast (true) or brake */
    int32_t enc_offset;    /* raw encoder count of position 0 */
    float est;             /* open-loop position estimate, counts */
    int32_t pos;           /* position now (encoder or estimate) */
    int32_t target;
    int16_t duty;          /* commanded now, per mille */
    int32_t progress_pos;
    uint32_t progress_ms;
    uint32_t last_ms;
    int16_t drive_duty;    /* MOTOR_DUTY: the duty asked for, per mille */
    int32_t away_ref;      /* furthest position reached the way the duty drives */
    bool window;           /* the zero is known: the position window is checked */
    bool stalled;          /* latched until motor_goto/motor_drive/motor_off */
    bool runaway;          /* latched until motor_goto/motor_drive/motor_off */
} motor_t;

void motor_init(motor_t *m, uint8_t ch, uint32_t now_ms);

/* Declare the current position as 0 (CALIBRATE). */
void motor_zero(motor_t *m);

/* Declare the current position to be pos counts (homing: the slack end found
 * some counts back). Uses p's encoder sign. */
void motor_set_position(motor_t *m, const motor_params_t *p, int32_t pos);

/* Drive to target counts (position mode). */
void motor_goto(motor_t *m, int32_t target, uint32_t now_ms);

/* Drive at a constant duty (per mille, + winds), slew-limited, no position
 * target: homing. Stall and runaway checks stay on. */
void motor_drive(motor_t *m, int16_t duty, uint32_t now_ms);

/* The zero is known (true after homing) or not (after a reset): whether the
 * position window [-margin, travel + margin] is checked. */
void motor_window(motor_t *m, bool known);

/* Stop driving: brake (coast = false) or let the motor turn freely. Takes effect at once. */
void motor_off(motor_t *m, bool coast);

/* Every tick: read the encoder, compute and apply the duty, detect a stall or a runaway. */
void motor_step(motor_t *m, const motor_params_t *p, uint32_t now_ms);

/* Position within tolerance of target. */
bool motor_at(const motor_t *m, int32_t target);

#endif /* MANDUCA_MOTOR_H */
