/* plant_contact.c - the two contacts: friction field, lateral pressure gradient and the
 * quasi-static plan-view motion by minimum dissipation (see plant.h). */
#include "plant_internal.h"

#include <math.h>
#include <string.h>

/* ------------------------------------------------------------------ contacts */

double plant_surface_factor(const plant_t *pl, double x_mm, double y_mm)
{
    double var = pl->p.mu_var * pl->p.spread;
    if (var <= 0.0) return 1.0;
    double gx = x_mm / pl->p.mu_var_len_mm, gy = y_mm / pl->p.mu_var_len_mm;
    double fx = floor(gx), fy = floor(gy), tx = gx - fx, ty = gy - fy;
    int64_t ix = (int64_t)fx, iy = (int64_t)fy;
    double v[4];
    for (int k = 0; k < 4; k++) {
        uint64_t h = prng_hash(pl->seed ^ prng_hash((uint64_t)(ix + (k & 1)) * 0x9E3779B1ull ^
                                                    prng_hash((uint64_t)(iy + (k >> 1)))));
        v[k] = ((double)(h >> 11) * (1.0 / 9007199254740992.0) * 2.0 - 1.0) * 1.7320508;
    }
    tx = tx * tx * (3 - 2 * tx);
    ty = ty * ty * (3 - 2 * ty);
    double val = (v[0] * (1 - tx) + v[1] * tx) * (1 - ty) + (v[2] * (1 - tx) + v[3] * tx) * ty;
    double m = 1.0 + var * val;
    return m < 0.3 ? 0.3 : m;
}

/* lateral pressure slope: the static-stress gradient, whose sign follows (d - d_zero)
 * and whose size is the same at the two extreme designs (paper, Actuator Design: the
 * simple S and the I "have a similar effect on deformation but in opposite
 * directions"); it grows linearly with the tendon tension where the tendon leaves the
 * capsule (motor side, so the capstan makes it larger while winding than while
 * releasing). alpha is the slope of a full-width linear pressure (alpha = 1: one edge
 * just unloaded); the centre of pressure is alpha w / 6. Beyond alpha = 1 the pad's edge
 * lifts: the pressure on the compliant pad (a Winkler foundation) stays linear over the
 * part still in contact, a triangle from the loaded edge whose centroid carries the
 * moment, so the centre of pressure keeps moving out toward that edge (at most 0.45 w
 * here, where the contact is a 15 % strip). The two ends are images under the robot's
 * 180-degree symmetry: opposite sign. */
static double grad_of_design(const sim_params_t *p)
{
    /* zero at d_zero, grad_extreme at the two extreme designs (attachment exit_edge off
     * either edge: the simple S and the I path), linear in d on each side */
    double d0 = p->grad_d_zero_mm, d = p->d_mm;
    double ext = d < d0 ? p->exit_edge_mm : p->body_width_mm - p->exit_edge_mm;
    double span = fabs(ext - d0) > 1e-9 ? ext - d0 : 1e-9;
    return (d < d0 ? -1.0 : 1.0) * p->grad_extreme * (d - d0) / span;
}

void plant_contact_gradients(plant_t *pl)
{
    const sim_params_t *p = &pl->p;
    for (int m = 0; m < SIM_MECHS; m++) {
        double t = pl->tension_m[m];
        /* linear in the load, as the linear-elastic static analysis it comes from */
        double a = grad_of_design(p) * t / p->grad_tension_n;
        a += 6.0 * p->mass_capsule_kg * G_N_PER_KG * p->motor_offset_mm /
             (pl->normal[m] * p->body_width_mm);
        a *= (m == 0) ? 1.0 : -1.0;
        pl->alpha[m] = a > 2.7 ? 2.7 : (a < -2.7 ? -2.7 : a);
        pl->ecc[m] = pl->alpha[m] * p->body_width_mm / 6.0;
    }
}

/* normal force of each of the n elements across the width w for the load N at lateral
 * eccentricity e: the linear (|e| <= w/6) or lifted (triangle) pressure integrated over
 * each element exactly */
static void patch_loads(double N, double e, double w, double out[PLANT_CONTACT_ELEMS])
{
    double lo = -0.5 * w, dw = w / PLANT_CONTACT_ELEMS;
    double ae = fabs(e), sg = e >= 0 ? 1.0 : -1.0;
    for (int k = 0; k < PLANT_CONTACT_ELEMS; k++) {
        double y0 = lo + k * dw, y1 = y0 + dw;
        if (ae <= w / 6.0) {
            /* p(y) = N/w (1 + 12 e y / w^2) */
            double f = (y1 - y0) + 6.0 * e * (y1 * y1 - y0 * y0) / (w * w);
            out[k] = N / w * f;
            continue;
        }
        /* contact over b = 3 (w/2 - |e|) from the loaded edge; p falls linearly to 0 */
        double b = 3.0 * (0.5 * w - ae);
        /* distance from the loaded edge of the element's ends */
        double u0 = sg > 0 ? 0.5 * w - y1 : y0 + 0.5 * w, u1 = u0 + dw;
        if (u0 >= b) { out[k] = 0.0; continue; }
        if (u1 > b) u1 = b;
        /* p(u) = 2N/b (1 - u/b) */
        out[k] = 2.0 * N / b * ((u1 - u0) - (u1 * u1 - u0 * u0) / (2.0 * b));
    }
}

/* Elastomer friction grows with sliding rate, logarithmically (a few per cent per
 * decade of velocity): mu(v) = mu (1 + beta ln(1 + v/v0)). That law is scale-free,
 * so in the normalised problem (unit chord change) it reads the same with v the
 * element's share of the stroke; v0 keeps it Coulomb at incipient slip. Two contacts
 * whose capacities differ by a few per cent then share the slip (in the ratio
 * exp(dmu / (beta mu))) instead of the split being all-or-nothing or undetermined;
 * clearly weaker ones (soft vs hard, locked vs free) still take all of it. */
#define PLANT_RATE_BETA 0.04   /* ~10 % per decade, rubber-like */
#define PLANT_RATE_V0 0.01     /* mu-weighted share of the stroke */

typedef struct {
    double y[PLANT_CONTACT_ELEMS];
    double pw[2][PLANT_CONTACT_ELEMS];   /* normal force of each element, N */
    double mu_plus[2], mu_minus[2], mu_lat[2]; /* per end, by direction of dx in robot x */
    double fk[2][PLANT_CONTACT_ELEMS];   /* the floor's friction factor under each element */
    double imp_x[2], imp_y[2], imp_w[2];  /* each end's imposed motion (body deformation) */
    double tip_x[2], tip_y[2];           /* each contact's tip in the frame, mm */
    double half_c;
    double nap, nap_x, nap_y;            /* directional part of the floor's friction, and the
                                            nap's direction in the robot frame */
    double eps;
} contact_problem_t;

static void setup_contacts(plant_t *pl, contact_problem_t *cp, const double rel[3])
{
    const sim_params_t *p = &pl->p;
    double w = p->body_width_mm, ct = cos(pl->theta), st = sin(pl->theta);
    cp->half_c = 0.5 * pl->chord;
    cp->eps = 1e-5;
    /* a pile floor resists sliding against its nap more than with it: mu (1 - n cos),
     * n = (1 - r) / (1 + r), r = with / against. That is |v| minus a linear term in v, so
     * the dissipation stays convex. */
    cp->nap = (1.0 - p->mu_nap_ratio) / (1.0 + p->mu_nap_ratio);
    double nd = p->nap_dir_deg * DEG_TO_RAD - pl->theta;
    cp->nap_x = cos(nd);
    cp->nap_y = sin(nd);
    for (int k = 0; k < PLANT_CONTACT_ELEMS; k++)
        cp->y[k] = ((k + 0.5) / PLANT_CONTACT_ELEMS - 0.5) * w;
    for (int e = 0; e < 2; e++) {
        double sx = e == 0 ? -1.0 : 1.0;
        cp->tip_x[e] = sx * cp->half_c;
        cp->tip_y[e] = sx * 0.5 * pl->plan_dy;
        cp->imp_x[e] = sx * 0.5 * rel[0];
        cp->imp_y[e] = sx * 0.5 * rel[1];
        cp->imp_w[e] = sx * 0.5 * rel[2];
        double wx = pl->x + ct * cp->tip_x[e] - st * cp->tip_y[e];
        double wy = pl->y + st * cp->tip_x[e] + ct * cp->tip_y[e];
        double pw[PLANT_CONTACT_ELEMS];
        patch_loads(pl->normal[e], pl->ecc[e], w, pw);
        /* the floor's friction is felt where each element touches it: a 60 mm line
         * contact spans about two correlation lengths of the field and averages it;
         * the contact's own re-seating factor multiplies it */
        for (int k = 0; k < PLANT_CONTACT_ELEMS; k++) {
            cp->pw[e][k] = pw[k];
            double field = plant_surface_factor(pl, wx - st * cp->y[k], wy + ct * cp->y[k]);
            cp->fk[e][k] = pl->end_mu[e] * pl->seat[e] * field;
        }
        if (p->mech_type[e] == SIM_MECH_VIRTUAL_GRIP) {
            double mu = p->mu[pl->material[e]];
            cp->mu_plus[e] = cp->mu_minus[e] = mu;
            /* the contact's friction tensor (sim_api.h mu_lat_ratio): sideways / lengthwise */
            cp->mu_lat[e] = mu * p->mu_lat_ratio[pl->material[e] == SIM_MAT_HARD ? 1 : 0];
        } else {
            /* the clutch's free direction in robot x: the way this end moves when its
             * own tendon is tensioned (rear +x, front -x), or the opposite */
            double tension_dir = e == 0 ? 1.0 : -1.0;
            double free_dir = p->preferred_dir[e] == 0 ? tension_dir : -tension_dir;
            double mf = p->mu[SIM_MAT_ROLLER_FREE], ml = p->mu[SIM_MAT_ROLLER_LOCKED];
            cp->mu_plus[e] = free_dir > 0 ? mf : ml;
            cp->mu_minus[e] = free_dir > 0 ? ml : mf;
            cp->mu_lat[e] = p->mu_lateral_df;
        }
    }
}

/* dissipation W(q) for q = (u, v, omega), and its gradient and Hessian if g != NULL */
static double dissipation(const contact_problem_t *cp, const double q[3], double g[3], double h[3][3])
{
    double W = 0.0;
    if (g) { memset(g, 0, 3 * sizeof(double)); memset(h, 0, 9 * sizeof(double)); }
    for (int e = 0; e < 2; e++) {
        double dy = q[1] + cp->imp_y[e] + q[2] * cp->tip_x[e];
        for (int k = 0; k < PLANT_CONTACT_ELEMS; k++) {
            double pw = cp->pw[e][k], fk = cp->fk[e][k];
            if (pw <= 0.0) continue;
            double my = cp->mu_lat[e] * fk, my2 = my * my;
            double dx = q[0] + cp->imp_x[e] - (q[2] + cp->imp_w[e]) * cp->y[k] - q[2] * cp->tip_y[e];
            double mx = (dx >= 0 ? cp->mu_plus[e] : cp->mu_minus[e]) * fk, mx2 = mx * mx;
            double r = sqrt(mx2 * dx * dx + my2 * dy * dy + cp->eps * cp->eps);
            double a = r - cp->eps; /* ~ mu |slip| */
            double lg = log1p(a / PLANT_RATE_V0);
            double mn = cp->nap * fmin(mx, my);  /* the nap's share of mu */
            W += pw * (a + PLANT_RATE_BETA * ((a + PLANT_RATE_V0) * lg - a) -
                       mn * (dx * cp->nap_x + dy * cp->nap_y));
            if (!g) continue;
            double f1 = 1.0 + PLANT_RATE_BETA * lg;             /* dF/da */
            double f2 = PLANT_RATE_BETA / (a + PLANT_RATE_V0);  /* d2F/da2 */
            double ax = mx2 * dx / r, ay = my2 * dy / r;        /* grad a */
            double gx = pw * (f1 * ax - mn * cp->nap_x), gy = pw * (f1 * ay - mn * cp->nap_y);
            double hxx = pw * (f1 * (mx2 - ax * ax) / r + f2 * ax * ax);
            double hyy = pw * (f1 * (my2 - ay * ay) / r + f2 * ay * ay);
            double hxy = pw * (-f1 * ax * ay / r + f2 * ax * ay);
            double jx[3] = {1.0, 0.0, -cp->y[k] - cp->tip_y[e]}, jy[3] = {0.0, 1.0, cp->tip_x[e]};
            for (int i = 0; i < 3; i++) {
                g[i] += gx * jx[i] + gy * jy[i];
                for (int j = 0; j < 3; j++)
                    h[i][j] += hxx * jx[i] * jx[j] + hyy * jy[i] * jy[j] +
                               hxy * (jx[i] * jy[j] + jy[i] * jx[j]);
            }
        }
    }
    return W;
}

static bool solve3(double a[3][3], const double b[3], double x[3])
{
    double det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) -
                 a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
                 a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    if (!(fabs(det) > 1e-300)) return false;
    for (int c = 0; c < 3; c++) {
        double m[3][3];
        memcpy(m, a, sizeof m);
        for (int r = 0; r < 3; r++) m[r][c] = b[r];
        x[c] = (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])) / det;
    }
    return true;
}

/* damped Newton on the convex dissipation, unit chord change (the motion is
 * homogeneous of degree one in dc, so it is scaled afterwards) */
static void minimise(const contact_problem_t *cp, double q[3])
{
    double g[3], h[3][3], step[3], W = dissipation(cp, q, g, h);
    for (int it = 0; it < 40; it++) {
        for (int i = 0; i < 3; i++) h[i][i] += 1e-12;
        if (!solve3(h, g, step)) break;
        /* the full step is taken almost always: evaluate it with its derivatives */
        double t = 1.0, trial[3], g1[3], h1[3][3];
        for (int i = 0; i < 3; i++) trial[i] = q[i] - step[i];
        double Wt = dissipation(cp, trial, g1, h1);
        bool have_derivs = true;
        for (int ls = 0; ls < 30 && Wt > W; ls++) {
            t *= 0.5;
            for (int i = 0; i < 3; i++) trial[i] = q[i] - t * step[i];
            Wt = dissipation(cp, trial, NULL, NULL);
            have_derivs = false;
        }
        if (Wt > W) break;
        double moved = fabs(t * step[0]) + fabs(t * step[1]) + fabs(t * step[2]) * cp->half_c;
        memcpy(q, trial, sizeof trial);
        if (moved < 1e-7) break; /* mm per mm of chord change: converged */
        if (have_derivs) {
            W = Wt;
            memcpy(g, g1, sizeof g);
            memcpy(h, h1, sizeof h);
        } else {
            W = dissipation(cp, q, g, h);
        }
    }
}

void plant_contact_step(plant_t *pl, const double rel_in[3])
{
    for (int m = 0; m < SIM_MECHS; m++) pl->slipping[m] = false;
    /* tiny changes of the body's shape (the tail of its relaxation) are collected and
     * applied together: the motion is homogeneous of degree one in them */
    double rel[3];
    for (int i = 0; i < 3; i++) {
        rel[i] = rel_in[i] + pl->pending_rel[i];
        pl->pending_rel[i] = 0.0;
    }
    double n = sqrt(rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2] * 0.25 * pl->chord * pl->chord);
    if (n < 1e-6) {
        for (int i = 0; i < 3; i++) pl->pending_rel[i] = rel[i];
        return;
    }
    double unit[3] = {rel[0] / n, rel[1] / n, rel[2] / n};
    contact_problem_t cp;
    setup_contacts(pl, &cp, unit);
    double *q = pl->qhat[rel[0] > 0 ? 0 : 1];
    minimise(&cp, q);
    double u = q[0] * n, v = q[1] * n, om = q[2] * n;
    double ct = cos(pl->theta), st = sin(pl->theta);
    pl->x += ct * u - st * v;
    pl->y += st * u + ct * v;
    pl->theta += om;
    for (int e = 0; e < 2; e++) {
        double ex = q[0] + cp.imp_x[e] - q[2] * cp.tip_y[e], ey = q[1] + cp.imp_y[e] + q[2] * cp.tip_x[e];
        pl->slipping[e] = sqrt(ex * ex + ey * ey) > 1e-3;
        if (pl->p.mech_type[e] == SIM_MECH_DIRECTIONAL_FRICTION && pl->slipping[e]) {
            double mu = ex >= 0 ? cp.mu_plus[e] : cp.mu_minus[e];
            int mat = mu < cp.mu_lat[e] && mu < pl->p.mu[SIM_MAT_ROLLER_LOCKED]
                          ? SIM_MAT_ROLLER_FREE : SIM_MAT_ROLLER_LOCKED;
            if (mat != pl->material[e]) pl->seat[e] = plant_seat_draw(pl);
            pl->material[e] = mat;
        }
    }
}
