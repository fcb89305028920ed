/*
 * behaviour.h - the behaviour controller of one friction mechanism: takes it to
 * a target behaviour (0/1) and holds it. Positions are tendon encoder counts
 * since calibration, 0 = rest (slack), T = tendon_travel * MOTOR_COUNTS_PER_MM.
 * The controller never commands a position outside [0, T].
 *
 * Virtual grip (mech_type 0), paper Eq. (1): behaviour 1 is psi > psi*,
 * behaviour 0 is psi < psi*. Winding increases psi (estimator.h).
 *   - measured behaviour: a Schmitt trigger on the filtered psi; it becomes 1
 *     above psi* + h and 0 below psi* - h (h = hysteresis) and keeps its value
 *     inside the band, so chatter inside the band never flips it. Before any
 *     sample it reads psi > psi*.
 *   - behaviour 1 winds the tendon toward T, behaviour 0 unwinds it toward 0
 *     (rest). The behaviour is reached when the filtered psi is past the band
 *     (psi > psi* + h for 1, psi < psi* - h for 0); with
 *     BEHAVIOUR_VG_FULL_STROKE (the default) the stroke then runs on to its
 *     end (T or rest), which is held; result ok. (BEHAVIOUR_VG_FULL_STROKE = 0
 *     stops and holds where psi crossed the band instead.) Why the full stroke:
 *     the two tendons overlap in the body, so where one end's psi crosses psi*
 *     depends on how far the other tendon is wound. Stopping at the crossing
 *     makes a state's tendon lengths depend on the path that reached it, and
 *     the learned rewards assume they do not (paper: a reward depends only on
 *     the two states). Measured on the emulator: with hold-at-crossing "00"
 *     kept both tendons partly wound (2.2 and 2.9 mm) and the reward of
 *     00 -> 10 varied from -0.14 to -0.39 mm with history; "11" reached from
 *     "10" or from "01" differed by 0.5..1.4 mm of tendon, and a learned gait
 *     missed its prediction by 40 %. With the full stroke each state is one
 *     pair of tendon lengths, and psi still decides whether it was reached.
 *   - travel end: if T (or 0) is reached and psi is not past the band, the
 *     controller waits there BEHAVIOUR_SETTLE_MS for the body to follow; still
 *     not past: result travel_limit (not a fault), and it holds that end.
 *   - hold, closed loop: the motor holds the hold position; if psi drifts back
 *     across psi* itself (behaviour 1: psi < psi*; 0: psi > psi*) the controller
 *     drives again toward the same end until psi is past the band, and holds the
 *     new position. Inside the band nothing moves (no flapping).
 * Directional friction (mech_type 1), paper Eq. (2): behaviour 1 moves the
 * tendon in the preferred direction, behaviour 0 the other way; one stroke
 * runs end to end, and the stroke ends by encoder travel:
 *   preferred_dir 0 (tension):    behaviour 1 -> T,  behaviour 0 -> 0
 *   preferred_dir 1 (relaxation): behaviour 1 -> 0,  behaviour 0 -> T
 * Result ok when the position is within MOTOR_POS_TOL of that end, which it
 * then holds. A stroke to the end it already sits at is done at once.
 * Either type: a transition not done within transition_timeout ends with
 * result timeout and holds where it is (the core then raises the
 * transition_timeout fault at once, whether or not the other mechanism is
 * still moving). A result, once given, is not replaced.
 */
#ifndef MANDUCA_BEHAVIOUR_H
#define MANDUCA_BEHAVIOUR_H

#include <stdbool.h>
#include <stdint.h>

#include "motor.h"

#define BEHAVIOUR_UNKNOWN   0xFFu
#define BEHAVIOUR_SETTLE_MS 300u
#define BEHAVIOUR_VG_FULL_STROKE 1  /* virtual grip strokes run to their end (see above) */

typedef enum {
    BEH_IDLE = 0,   /* no control: motor off */
    BEH_DRIVE,      /* transition: driving toward the travel end */
    BEH_AT_END,     /* transition: at the travel end, waiting for psi */
    BEH_HOLD,       /* holding the target behaviour (psi watched: virtual grip) */
    BEH_CORRECT,    /* hold: psi drifted back, driving again */
    BEH_HOLD_POS,   /* holding a position only (after STOP or travel_limit) */
} beh_phase_t;

typedef struct {
    uint8_t mech_type;
    uint8_t preferred_dir;
    float psi_star, hysteresis; /* deg */
    int32_t travel;             /* counts */
    uint32_t timeout_ms;
} beh_params_t;

typedef struct {
    beh_phase_t phase;
    uint8_t target;      /* behaviour driven to or held, BEHAVIOUR_UNKNOWN none */
    uint8_t measured;    /* Schmitt-trigger behaviour (VG), last finished stroke (DF) */
    bool done;           /* the transition has a result */
    uint8_t result;      /* RESULT_* of the last transition */
    int32_t end;         /* travel end driven toward */
    uint32_t start_ms, end_ms, at_end_ms;
    uint32_t corrections;/* hold corrections since the transition */
    bool lost;           /* a hold correction hit the travel end: behaviour not held */
} behaviour_t;

void behaviour_init(behaviour_t *b);

/* Start a transition of this mechanism to behaviour target (0/1). */
void behaviour_start(behaviour_t *b, motor_t *m, const beh_params_t *p, uint8_t target, uint32_t now_ms);

/* Every tick before motor_step: psi = filtered contact angle (deg, vs rest). */
void behaviour_step(behaviour_t *b, motor_t *m, const beh_params_t *p, float psi, uint32_t now_ms);

/* STOP: end a running transition with result stopped and hold the position now. */
void behaviour_stop_hold(behaviour_t *b, motor_t *m, uint32_t now_ms);

/* Fault: no control, motor braked (or coasting). */
void behaviour_idle(behaviour_t *b, motor_t *m, bool coast);

/* Where behaviour target drives the tendon: T or 0 (see the table above). */
int32_t behaviour_end(const beh_params_t *p, uint8_t target);

/* A transition is running (not done yet). */
bool behaviour_busy(const behaviour_t *b);

#endif /* MANDUCA_BEHAVIOUR_H */
