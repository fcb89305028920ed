/*
 * motor.c - position control, slew, open-loop estimate, stall and runaway
 * detection for one H-bridge channel (see motor.h).
 */
#include "motor.h"

#include "hal.h"
#include "hbridge.h"

static int32_t abs32(int32_t v)
{
    return v < 0 ? -v : v;
}

void motor_init(motor_t *m, uint8_t ch, uint32_t now_ms)
{
    *m = (motor_t){0};
    m->ch = ch;
    m->enc_offset = hal_encoder_read(ch);
    m->last_ms = now_ms;
    m->progress_ms = now_ms;
}

void motor_zero(motor_t *m)
{
    m->enc_offset = hal_encoder_read(m->ch);
    m->est = 0.0f;
    m->pos = 0;
    m->progress_pos = 0;
    m->away_ref = 0;
}

void motor_set_position(motor_t *m, const motor_params_t *p, int32_t pos)
{
    int32_t raw = hal_encoder_read(m->ch);
    m->enc_offset = p->enc_sign < 0 ? raw + pos : raw - pos;
    m->est = (float)pos;
    m->pos = pos;
    m->progress_pos = pos;
    m->away_ref = pos;
}

void motor_window(motor_t *m, bool known)
{
    m->window = known;
}

static void start_driving(motor_t *m, motor_mode_t mode, uint32_t now_ms)
{
    if (m->mode != mode) {
        m->progress_pos = m->pos;
        m->progress_ms = now_ms;
        m->away_ref = m->pos;
    }
    m->mode = mode;
    m->stalled = false;
    m->runaway = false;
}

void motor_goto(motor_t *m, int32_t target, uint32_t now_ms)
{
    start_driving(m, MOTOR_POSITION, now_ms);
    m->target = target;
}

void motor_drive(motor_t *m, int16_t duty, uint32_t now_ms)
{
    start_driving(m, MOTOR_DUTY, now_ms);
    m->drive_duty = duty;
}

void motor_off(motor_t *m, bool coast)
{
    m->mode = MOTOR_OFF;
    m->coast = coast;
    m->duty = 0;
    m->stalled = false;
    m->runaway = false;
    if (coast) {
        hbridge_coast(m->ch);
    } else {
        hbridge_set(m->ch, 0);
    }
}

bool motor_at(const motor_t *m, int32_t target)
{
    return abs32(target - m->pos) <= MOTOR_POS_TOL;
}

static int16_t wanted_duty(const motor_t *m, const motor_params_t *p)
{
    if (m->mode == MOTOR_DUTY) {
        return m->drive_duty;
    }
    int32_t err = m->target - m->pos;
    if (abs32(err) <= MOTOR_POS_TOL) {
        return 0;
    }
    int32_t mag = p->duty_limit;
    if (p->has_encoder) {
        mag = abs32(err) * MOTOR_KP_PERMILLE;
        if (mag < MOTOR_MIN_DUTY) {
            mag = MOTOR_MIN_DUTY;
        }
        if (mag > p->duty_limit) {
            mag = p->duty_limit;
        }
    }
    return (int16_t)(err > 0 ? mag : -mag);
}

static int16_t slew(int16_t now, int16_t want, uint32_t dt_ms)
{
    if (want == 0 || (now > 0 && want < 0) || (now < 0 && want > 0)) {
        return 0; /* stop at once; a reversal restarts from zero */
    }
    int32_t step = (int32_t)(MOTOR_SLEW * (dt_ms ? dt_ms : 1u));
    int32_t mag = abs32(want), cur = abs32(now);
    if (mag > cur + step) {
        mag = cur + step;
    }
    return (int16_t)(want > 0 ? mag : -mag);
}

static void update_position(motor_t *m, const motor_params_t *p, uint32_t dt_ms)
{
    if (p->has_encoder) {
        m->pos = (p->enc_sign < 0 ? -1 : 1) * (hal_encoder_read(m->ch) - m->enc_offset);
        return;
    }
    if (p->duty_limit > 0 && p->open_loop_ms > 0u) {
        float rate = (float)p->travel / (float)p->open_loop_ms; /* counts/ms at duty_limit */
        m->est += rate * (float)dt_ms * (float)m->duty / (float)p->duty_limit;
    }
    m->pos = (int32_t)m->est;
}

static void check_stall(motor_t *m, const motor_params_t *p, uint32_t now_ms)
{
    if (!p->has_encoder || abs32(m->duty) <= MOTOR_DEAD_BAND ||
        abs32(m->pos - m->progress_pos) >= MOTOR_STALL_PROGRESS) {
        m->progress_pos = m->pos;
        m->progress_ms = now_ms;
        return;
    }
    if (now_ms - m->progress_ms >= p->stall_ms) {
        m->stalled = true;
    }
}

static void check_runaway(motor_t *m, const motor_params_t *p)
{
    if (!p->has_encoder) {
        return;
    }
    /* outside the window and driven further out (a shorter travel set mid-hold
     * drives back in: that is not a runaway) */
    if (m->window && ((m->pos < -MOTOR_RUNAWAY_MARGIN && m->duty < 0) ||
                      (m->pos > p->travel + MOTOR_RUNAWAY_MARGIN && m->duty > 0))) {
        m->runaway = true;
        return;
    }
    if (abs32(m->duty) <= MOTOR_DEAD_BAND) {
        m->away_ref = m->pos; /* not driven: nothing to compare with */
        return;
    }
    int32_t moved = m->duty > 0 ? m->pos - m->away_ref : m->away_ref - m->pos;
    if (moved > 0) {
        m->away_ref = m->pos; /* furthest point reached the commanded way */
    } else if (-moved >= MOTOR_RUNAWAY_COUNTS) {
        m->runaway = true;
    }
}

void motor_step(motor_t *m, const motor_params_t *p, uint32_t now_ms)
{
    uint32_t dt = now_ms - m->last_ms;
    if (dt > 10u) {
        dt = 10u; /* a late tick never integrates a long jump */
    }
    m->last_ms = now_ms;
    update_position(m, p, dt);
    if (m->mode == MOTOR_OFF) {
        return;
    }
    check_stall(m, p, now_ms);
    check_runaway(m, p);
    m->duty = slew(m->duty, wanted_duty(m, p), dt);
    hbridge_set(m->ch, (int16_t)(p->polarity < 0 ? -m->duty : m->duty));
}
