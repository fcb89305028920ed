/* plant_body.c - tendons in their channels (capstan), the viscoelastic body and its
 * side-view shape: contact angles, chord, normal loads (see plant.h). */
#include "plant_internal.h"

#include <math.h>
#include <string.h>

/* ------------------------------------------------------------------ tendons and body */

/* Channel (capstan) friction. The tendon slides in its bowden-like channel with
 * wrap angle beta = plan-view S turns + side-view bend, so the tension at the motor
 * is g = exp(mu beta) times the tension at the attachment while winding, 1/g times
 * while releasing, and anything in between while the tendon sticks in the channel.
 * With the tendon's stretch e = wound - s carried by its mean tension (T_a + T_m)/2,
 * the attachment force lies in [k_lo e, k_hi e], k_lo = 2 k_t/(1 + g) (winding),
 * k_hi = 2 k_t/(1 + 1/g) (releasing). Inside that band the tendon sticks and the body
 * coordinate s of that tendon does not move: a reversal takes a dead band of motor
 * travel before the body follows, and winding needs more motor force than the body
 * returns when released. */
enum { TENDON_SLACK = 0, TENDON_STICK, TENDON_WIND, TENDON_RELEASE };

static double capstan_gain(const plant_t *pl, int m)
{
    double bend = pl->s_mm[m] / pl->p.tendon_offset_mm; /* side-view wrap, rad */
    return exp(plant_channel_mu(pl, m) * (pl->beta_plan + bend));
}

/* implicit Euler step of the viscoelastic body, K (s' + r (s' - s)) = T, with each
 * tendon's row given by its mode */
static void body_solve(const plant_t *pl, const int mode[2], const double klo[2], const double khi[2],
                       double r, double s_new[2])
{
    double a[2][2], b[2];
    for (int i = 0; i < 2; i++) {
        double w = pl->wound_mm[i];
        b[i] = 0.0;
        for (int j = 0; j < 2; j++) {
            a[i][j] = pl->kb[i][j] * (1.0 + r);
            b[i] += r * pl->kb[i][j] * pl->s_mm[j];
        }
        if (mode[i] == TENDON_STICK) {
            a[i][0] = a[i][1] = 0.0;
            a[i][i] = 1.0;
            b[i] = pl->s_mm[i];
        } else if (mode[i] == TENDON_WIND || mode[i] == TENDON_RELEASE) {
            double k = mode[i] == TENDON_WIND ? klo[i] : khi[i];
            a[i][i] += k;
            b[i] += k * w;
        }
    }
    double det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    s_new[0] = (b[0] * a[1][1] - a[0][1] * b[1]) / det;
    s_new[1] = (a[0][0] * b[1] - a[1][0] * b[0]) / det;
}

/* force the body needs at tendon i for the step to s_new */
static double body_force(const plant_t *pl, int i, const double s_new[2], double r)
{
    double f = 0.0;
    for (int j = 0; j < 2; j++) f += pl->kb[i][j] * (s_new[j] * (1.0 + r) - r * pl->s_mm[j]);
    return f;
}

/* the mode that the solution contradicts least: returns the corrected mode */
static int check_mode(const plant_t *pl, int i, int mode, const double s_new[2], double klo, double khi, double r)
{
    double e = pl->wound_mm[i] - s_new[i];
    double ds = s_new[i] - pl->s_mm[i];
    switch (mode) {
    case TENDON_SLACK:
        if (e <= 0.0) return mode;
        return pl->wound_rate[i] > 0.0 ? TENDON_WIND : TENDON_STICK;
    case TENDON_STICK: {
        double f = body_force(pl, i, s_new, r);
        if (e <= 0.0 || f <= 0.0) return TENDON_SLACK;
        if (f < klo * e) return TENDON_WIND;
        if (f > khi * e) return TENDON_RELEASE;
        return mode;
    }
    case TENDON_WIND:
        if (e <= 0.0) return TENDON_SLACK;
        return ds >= 0.0 ? mode : TENDON_STICK;
    default: /* release */
        if (e <= 0.0) return TENDON_SLACK;
        return ds <= 0.0 ? mode : TENDON_STICK;
    }
}

void plant_tendon_body_step(plant_t *pl)
{
    const sim_params_t *p = &pl->p;
    double klo[SIM_MECHS], khi[SIM_MECHS], gain[SIM_MECHS];
    for (int m = 0; m < SIM_MECHS; m++) {
        /* the gearhead's output follows the motor within its backlash: on a reversal the
         * motor turns through the play before the pulley moves */
        double in = pl->motor[m].theta_rad / p->gear_ratio, half = 0.5 * p->backlash_deg * DEG_TO_RAD;
        double *out = &pl->gear_out[m];
        if (*out > in + half) *out = in + half;
        if (*out < in - half) *out = in - half;
        double w = p->pulley_r_mm * *out;
        pl->wound_rate[m] = (w - pl->wound_mm[m]) / PLANT_DT_S;
        pl->wound_mm[m] = w;
        gain[m] = capstan_gain(pl, m);
        klo[m] = 2.0 * p->tendon_k_n_mm / (1.0 + gain[m]);
        khi[m] = 2.0 * p->tendon_k_n_mm / (1.0 + 1.0 / gain[m]);
    }
    double r = p->body_relax_ms * 1e-3 / PLANT_DT_S; /* tau / dt */
    int mode[SIM_MECHS] = {pl->tendon_mode[0], pl->tendon_mode[1]};
    double s_new[SIM_MECHS];
    for (int it = 0; it < 8; it++) {
        body_solve(pl, mode, klo, khi, r, s_new);
        bool changed = false;
        for (int i = 0; i < 2; i++) {
            int want = check_mode(pl, i, mode[i], s_new, klo[i], khi[i], r);
            if (want != mode[i]) { mode[i] = want; changed = true; }
        }
        if (!changed) break;
    }
    for (int m = 0; m < SIM_MECHS; m++) {
        pl->tendon_mode[m] = mode[m];
        double e = pl->wound_mm[m] - s_new[m];
        double ta = 0.0;
        if (mode[m] == TENDON_WIND) ta = klo[m] * e;
        else if (mode[m] == TENDON_RELEASE) ta = khi[m] * e;
        else if (mode[m] == TENDON_STICK) ta = body_force(pl, m, s_new, r);
        ta = ta > 0.0 && e > 0.0 ? ta : 0.0;
        double tm = e > 0.0 ? 2.0 * p->tendon_k_n_mm * e - ta : 0.0;
        if (tm < ta / gain[m]) tm = ta / gain[m];
        if (tm > ta * gain[m]) tm = ta * gain[m];
        pl->s_mm[m] = s_new[m] > 0.0 ? s_new[m] : 0.0;
        pl->tension_a[m] = ta;
        pl->tension_m[m] = tm;
    }
}

/* ------------------------------------------------------------------ side-view shape */

typedef struct { double len, kappa; } seg_t;

static double i_sin(double p0, double k, double l)
{
    return fabs(k * l) < 1e-7 ? l * sin(p0 - 0.5 * k * l) : (cos(p0 - k * l) - cos(p0)) / k;
}

static double i_cos(double p0, double k, double l)
{
    return fabs(k * l) < 1e-7 ? l * cos(p0 - 0.5 * k * l) : (sin(p0) - sin(p0 - k * l)) / k;
}

/* curvature segments of the body from the elastic tendon forces (arch: kappa > 0
 * means the tangent angle decreases along the body, rear -> front) */
static int body_segments(const plant_t *pl, seg_t seg[3])
{
    const sim_params_t *p = &pl->p;
    double f[2] = {0, 0};
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++) f[i] += pl->kb[i][j] * pl->s_mm[j];
    double m1 = fmax(0.0, f[0]) * p->tendon_offset_mm, m2 = fmax(0.0, f[1]) * p->tendon_offset_mm;
    double L = p->body_len_mm, a = p->attach_len_mm;
    double b1 = fmin(a, L - a), b2 = fmax(a, L - a);
    double bounds[4] = {0, b1, b2, L};
    int n = 0;
    for (int k = 0; k < 3; k++) {
        double l = bounds[k + 1] - bounds[k], mid = 0.5 * (bounds[k] + bounds[k + 1]);
        if (l <= 0) continue;
        double m = (mid < a ? m1 : 0.0) + (mid > L - a ? m2 : 0.0);
        seg[n].len = l;
        seg[n].kappa = m / p->body_ei_nmm2;
        n++;
    }
    /* the body cannot fold through itself: cap the total bend at 150 deg */
    double total = 0;
    for (int k = 0; k < n; k++) total += seg[k].kappa * seg[k].len;
    if (total > 2.618)
        for (int k = 0; k < n; k++) seg[k].kappa *= 2.618 / total;
    return n;
}

/* vertical closure (both contact tips on the ground) -> F, and the chord -> dF */
static void closure(const plant_t *pl, const seg_t *seg, int n, double phi0, double *f, double *df,
                    double *phil)
{
    double lc = pl->p.capsule_len_mm, p0 = phi0, zs = lc * sin(phi0), xs = lc * cos(phi0);
    for (int k = 0; k < n; k++) {
        zs += i_sin(p0, seg[k].kappa, seg[k].len);
        xs += i_cos(p0, seg[k].kappa, seg[k].len);
        p0 -= seg[k].kappa * seg[k].len;
    }
    zs += lc * sin(p0);
    xs += lc * cos(p0);
    *f = zs;
    *df = xs;
    *phil = p0;
}

/* x of the body's centre of mass from the rear contact tip (12-point midpoint rule) */
static double body_com_x(const plant_t *pl, const seg_t *seg, int n, double phi0)
{
    double L = pl->p.body_len_mm, step = L / 12.0, acc = 0.0;
    double x0 = pl->p.capsule_len_mm * cos(phi0), p0 = phi0, s0 = 0.0;
    int k = 0;
    for (int i = 0; i < 12; i++) {
        double s = (i + 0.5) * step;
        while (k < n - 1 && s > s0 + seg[k].len) {
            x0 += i_cos(p0, seg[k].kappa, seg[k].len);
            p0 -= seg[k].kappa * seg[k].len;
            s0 += seg[k].len;
            k++;
        }
        acc += x0 + i_cos(p0, seg[k].kappa, s - s0);
    }
    return acc / 12.0;
}

void plant_shape_step(plant_t *pl)
{
    seg_t seg[3];
    int n = body_segments(pl, seg);
    double phi0 = pl->phi0, f, df, phil;
    for (int it = 0; it < 8; it++) {
        closure(pl, seg, n, phi0, &f, &df, &phil);
        if (fabs(f) < 1e-9) break;
        double step = f / df;
        if (step > 0.3) step = 0.3;
        if (step < -0.3) step = -0.3;
        phi0 -= step;
    }
    closure(pl, seg, n, phi0, &f, &df, &phil);
    pl->phi0 = phi0;
    pl->psi[0] = phi0;
    pl->psi[1] = -phil;
    pl->chord = df;
    const sim_params_t *p = &pl->p;
    double wb = p->mass_body_kg * G_N_PER_KG, wc = p->mass_capsule_kg * G_N_PER_KG;
    double xc = body_com_x(pl, seg, n, phi0);
    pl->normal[0] = wc + wb * (df - xc) / df;
    pl->normal[1] = wc + wb * xc / df;
}

