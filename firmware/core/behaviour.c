/*
 * behaviour.c - per-mechanism behaviour controller (semantics in behaviour.h).
 */
#include "behaviour.h"

#include "generated/manduca_proto.h"

void behaviour_init(behaviour_t *b)
{
    *b = (behaviour_t){0};
    b->phase = BEH_IDLE;
    b->target = BEHAVIOUR_UNKNOWN;
    b->measured = BEHAVIOUR_UNKNOWN;
    b->done = true;
    b->result = RESULT_OK;
}

int32_t behaviour_end(const beh_params_t *p, uint8_t target)
{
    if (p->mech_type == MECH_TYPE_DIRECTIONAL_FRICTION) {
        bool toward_tension = (target == 1u) == (p->preferred_dir == 0u);
        return toward_tension ? p->travel : 0;
    }
    return target == 1u ? p->travel : 0;
}

bool behaviour_busy(const behaviour_t *b)
{
    return !b->done;
}

/* the first result stands: a timeout is not turned into ok by a late crossing */
static void finish(behaviour_t *b, uint8_t result, uint32_t now_ms)
{
    if (b->done) {
        return;
    }
    b->done = true;
    b->result = result;
    b->end_ms = now_ms;
}

void behaviour_start(behaviour_t *b, motor_t *m, const beh_params_t *p, uint8_t target, uint32_t now_ms)
{
    b->target = target;
    b->end = behaviour_end(p, target);
    b->start_ms = now_ms;
    b->done = false;
    b->result = RESULT_OK;
    b->corrections = 0;
    b->lost = false;
    b->phase = BEH_DRIVE;
    motor_goto(m, b->end, now_ms);
}

static void update_measured(behaviour_t *b, const beh_params_t *p, float psi)
{
    if (p->mech_type != MECH_TYPE_VIRTUAL_GRIP) {
        return;
    }
    if (psi > p->psi_star + p->hysteresis) {
        b->measured = 1;
    } else if (psi < p->psi_star - p->hysteresis) {
        b->measured = 0;
    } else if (b->measured == BEHAVIOUR_UNKNOWN) {
        b->measured = psi > p->psi_star ? 1u : 0u;
    }
}

/* psi past the band on the target's side */
static bool past_band(const beh_params_t *p, uint8_t target, float psi)
{
    return target == 1u ? psi > p->psi_star + p->hysteresis : psi < p->psi_star - p->hysteresis;
}

/* psi back across psi* itself, away from the target */
static bool drifted_back(const beh_params_t *p, uint8_t target, float psi)
{
    return target == 1u ? psi < p->psi_star : psi > p->psi_star;
}

static void hold_here(behaviour_t *b, motor_t *m, beh_phase_t phase, uint32_t now_ms)
{
    b->phase = phase;
    motor_goto(m, m->pos < 0 ? 0 : m->pos, now_ms);
}

/* reached: hold the stroke end (full stroke) or where psi crossed the band */
static void hold_reached(behaviour_t *b, motor_t *m, uint32_t now_ms)
{
    if (BEHAVIOUR_VG_FULL_STROKE) {
        b->phase = BEH_HOLD;
        motor_goto(m, b->end, now_ms);
    } else {
        hold_here(b, m, BEH_HOLD, now_ms);
    }
}

static void step_grip(behaviour_t *b, motor_t *m, const beh_params_t *p, float psi, uint32_t now_ms)
{
    switch (b->phase) {
    case BEH_DRIVE:
    case BEH_CORRECT:
        if (BEHAVIOUR_VG_FULL_STROKE && past_band(p, b->target, psi) && !motor_at(m, b->end)) {
            return; /* past the band: the stroke runs on to its end */
        }
        if (past_band(p, b->target, psi)) {
            if (b->phase == BEH_DRIVE) {
                finish(b, RESULT_OK, now_ms);
            }
            hold_reached(b, m, now_ms);
        } else if (motor_at(m, b->end)) {
            if (b->phase == BEH_DRIVE) {
                b->at_end_ms = now_ms;
                b->phase = BEH_AT_END;
            } else { /* a hold correction used up the travel: hold the end */
                b->lost = true;
                b->phase = BEH_HOLD_POS;
            }
        }
        return;
    case BEH_AT_END:
        if (past_band(p, b->target, psi)) {
            finish(b, RESULT_OK, now_ms);
            hold_reached(b, m, now_ms);
        } else if (now_ms - b->at_end_ms >= BEHAVIOUR_SETTLE_MS) {
            finish(b, RESULT_TRAVEL_LIMIT, now_ms);
            b->phase = BEH_HOLD_POS; /* keeps holding the end */
        }
        return;
    case BEH_HOLD:
        if (drifted_back(p, b->target, psi)) {
            b->corrections++;
            b->phase = BEH_CORRECT;
            motor_goto(m, b->end, now_ms);
        }
        return;
    default:
        return;
    }
}

static void step_directional(behaviour_t *b, motor_t *m, uint32_t now_ms)
{
    if (b->phase == BEH_DRIVE && motor_at(m, b->end)) {
        finish(b, RESULT_OK, now_ms);
        b->measured = b->target;
        b->phase = BEH_HOLD; /* holds the stroke end */
    }
}

void behaviour_step(behaviour_t *b, motor_t *m, const beh_params_t *p, float psi, uint32_t now_ms)
{
    update_measured(b, p, psi);
    if (b->phase == BEH_IDLE) {
        return;
    }
    if (p->mech_type == MECH_TYPE_DIRECTIONAL_FRICTION) {
        step_directional(b, m, now_ms);
    } else {
        step_grip(b, m, p, psi, now_ms);
    }
    if (!b->done && now_ms - b->start_ms >= p->timeout_ms) {
        finish(b, RESULT_TIMEOUT, now_ms);
        hold_here(b, m, BEH_HOLD_POS, now_ms); /* stop driving (the app raises the fault) */
    }
}

void behaviour_stop_hold(behaviour_t *b, motor_t *m, uint32_t now_ms)
{
    if (!b->done) {
        finish(b, RESULT_STOPPED, now_ms);
    }
    if (b->phase != BEH_IDLE) {
        hold_here(b, m, BEH_HOLD_POS, now_ms);
    }
}

void behaviour_idle(behaviour_t *b, motor_t *m, bool coast)
{
    b->phase = BEH_IDLE;
    motor_off(m, coast);
}
