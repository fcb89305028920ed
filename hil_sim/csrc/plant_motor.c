/* plant_motor.c - H-bridge, DC motor + gearhead, quadrature encoder (see plant.h). */
#include "plant_internal.h"

#include <math.h>
#include <string.h>

/* ------------------------------------------------------------------ motor and bridge */

/* terminal voltage the bridge applies (averaged over the PWM period), and whether a
 * current path exists (coast = none) */
static double bridge_voltage(const plant_t *pl, const plant_drive_t *d, int m, bool *conducting)
{
    bool a = d->in1[m], b = d->in2[m];
    double duty = d->pwm_permille[m] > 1000 ? 1.0 : d->pwm_permille[m] / 1000.0;
    *conducting = d->stby && (a || b);
    if (!*conducting) return 0.0;
    if (a && b) return 0.0;                      /* short brake */
    double sign = pl->motor[m].leads_swapped ? -1.0 : 1.0;
    return sign * (a ? 1.0 : -1.0) * duty * pl->p.supply_v; /* off-phase: short brake */
}

void plant_motor_step(plant_t *pl, const plant_drive_t *d, int m)
{
    const sim_params_t *p = &pl->p;
    plant_motor_t *mo = &pl->motor[m];
    bool cond;
    double va = bridge_voltage(pl, d, m, &cond);
    double rt = p->motor_r_ohm + p->bridge_r_ohm, k = p->motor_kt_nm_a;
    mo->duty = cond ? va / p->supply_v : 0.0;
    if (mo->stalled) {
        mo->omega = 0.0;
        mo->current_a = cond ? va / rt : 0.0;
        return;
    }
    double r_m = p->pulley_r_mm * 1e-3;
    double t_m = pl->tension_m[m];
    /* tendon load at the rotor: efficiency against the motor when it winds (drives),
     * for it when the tendon back-drives the gearhead */
    double load = t_m * r_m / p->gear_ratio;
    load = mo->omega >= 0.0 ? load / p->gear_eff : load * p->gear_eff;
    double kk = cond ? k * k / rt : 0.0;
    double drive = (cond ? k * va / rt : 0.0) - load;
    double tc = k * p->motor_noload_a;
    double den = p->motor_j_kgm2 + PLANT_DT_S * (kk + p->motor_visc_nms);
    double num = p->motor_j_kgm2 * mo->omega + PLANT_DT_S * drive;
    double w_free = num / den;
    double w_new;
    if (fabs(num) <= PLANT_DT_S * tc) w_new = 0.0; /* stiction holds */
    else w_new = (num - copysign(PLANT_DT_S * tc, num)) / den;
    if (mo->omega != 0.0 && w_new * mo->omega < 0.0 && w_free * mo->omega >= 0.0) w_new = 0.0;
    mo->omega = w_new;
    mo->theta_rad += w_new * PLANT_DT_S;
    mo->current_a = cond ? (va - k * w_new) / rt : 0.0;
}

void plant_encoder_step(plant_t *pl, int m)
{
    plant_motor_t *mo = &pl->motor[m];
    int64_t c = (int64_t)floor(mo->theta_rad / TWO_PI * pl->p.encoder_cpr);
    int64_t delta = c - mo->count_true;
    mo->count_true = c;
    int64_t n = delta < 0 ? -delta : delta, kept = n;
    if (mo->loss_fraction > 0.0) {
        if (n > 4096) n = 4096; /* bounded per tick; never reached at 1 ms */
        kept = 0;
        for (int64_t i = 0; i < n; i++)
            if (prng_uniform(&pl->rng) >= mo->loss_fraction) kept++;
    }
    if (mo->encoder_reversed) kept = -kept;
    mo->count_read += (int32_t)(delta < 0 ? -kept : kept);
}

