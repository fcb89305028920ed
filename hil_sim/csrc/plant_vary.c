/* plant_vary.c - why one transition differs from the next on a real robot.
 *
 * Each mechanism is mechanics with a parameter of its own (sim_params_t, sources in
 * hil_sim/README.md "Variation"), and all are scaled together by p.spread (0 = the
 * deterministic plant). Nothing here touches the pose or a reward: the draws change a
 * friction coefficient or a contact geometry, and the motion follows from the
 * mechanics, so the variation is correlated and state dependent as on a robot.
 *
 *  - Make (mu_end_var): the two capsules' pads and edges are never alike (print, cure,
 *    wear); each capsule's friction factor is drawn once per robot (its seed). It decides
 *    the near-ties between two ends of one material consistently for that robot.
 *  - Re-seating (mu_seat_var): the static friction of an elastomer or plastic contact
 *    that re-forms on a floor scatters from one placement to the next (dust, micro
 *    texture, the pad's local wear). A contact re-forms when its material changes
 *    (virtual grip M1 <-> M2, a clutch locking or freeing), and keeps that factor until
 *    it re-forms again.
 *  - Critical-angle jitter (psi_star_jitter_deg): where the capsule's contact passes
 *    from the soft pad to the hard edge depends on how the pad is compressed and where
 *    the edge touches, so each crossing happens at a slightly different psi.
 *  - Channel friction scatter (channel_mu_var, channel_mu_len_mm): the tendon meets the
 *    printed channel's layer lines at other points on every stroke (it twists and
 *    settles), so the capstan friction is a field along the travel whose phase moves
 *    from stroke to stroke.
 * The floor's own friction field (mu_var, plant_contact.c) is scaled by spread too.
 */
#include "plant_internal.h"

#include <math.h>

static double spread(const plant_t *pl) { return pl->p.spread; }

void plant_vary_init(plant_t *pl)
{
    prng_seed(&pl->vrng, pl->seed ^ 0x7661727931ull);
    double e = spread(pl) * pl->p.mu_end_var;
    for (int m = 0; m < SIM_MECHS; m++) {
        double f = 1.0 + (e > 0.0 ? e * prng_gauss(&pl->vrng) : 0.0);
        pl->end_mu[m] = f < 0.5 ? 0.5 : (f > 1.5 ? 1.5 : f);
        pl->seat[m] = 1.0;
        pl->psi_thr[m] = pl->p.psi_star_deg[m] * DEG_TO_RAD;
        pl->chan_off[m] = 0.0;
        pl->stroke_dir[m] = 0;
    }
}

double plant_seat_draw(plant_t *pl)
{
    double s = spread(pl) * pl->p.mu_seat_var;
    if (s <= 0.0) return 1.0;
    double f = 1.0 + s * prng_gauss(&pl->vrng);
    return f < 0.5 ? 0.5 : (f > 1.5 ? 1.5 : f);
}

/* the angle at which the contact of capsule m next changes material: from soft to hard
 * when it is soft now, back when it is hard; never on the far side of psi now, so a
 * fresh draw cannot switch the material back at once */
double plant_psi_threshold(plant_t *pl, int m, bool soft_now)
{
    double star = pl->p.psi_star_deg[m] * DEG_TO_RAD;
    double s = spread(pl) * pl->p.psi_star_jitter_deg * DEG_TO_RAD;
    double thr = star + (s > 0.0 ? s * prng_gauss(&pl->vrng) : 0.0);
    double margin = 0.05 * DEG_TO_RAD;
    if (soft_now && thr < pl->psi[m] + margin) thr = pl->psi[m] + margin;
    if (!soft_now && thr > pl->psi[m] - margin) thr = pl->psi[m] - margin;
    return thr;
}

/* smooth seeded 1-D field, zero mean, unit variance (value noise, smoothstep) */
static double field_1d(uint64_t seed, double u)
{
    double f = floor(u), t = u - f;
    int64_t i = (int64_t)f;
    double v[2];
    for (int k = 0; k < 2; k++) {
        uint64_t h = prng_hash(seed ^ prng_hash((uint64_t)(i + k) * 0x9E3779B97F4A7C15ull));
        v[k] = ((double)(h >> 11) * (1.0 / 9007199254740992.0) * 2.0 - 1.0) * 1.7320508;
    }
    t = t * t * (3.0 - 2.0 * t);
    return v[0] * (1.0 - t) + v[1] * t;
}

double plant_channel_mu(const plant_t *pl, int m)
{
    const sim_params_t *p = &pl->p;
    double s = spread(pl) * p->channel_mu_var;
    if (s <= 0.0) return p->channel_mu;
    double u = (pl->wound_mm[m] + pl->chan_off[m]) / p->channel_mu_len_mm;
    double f = 1.0 + s * field_1d(pl->seed ^ (0x6368616Eull + (uint64_t)m), u);
    return p->channel_mu * (f < 0.2 ? 0.2 : f);
}

/* a tendon that reverses (or starts) its travel meets the channel somewhere else */
void plant_vary_stroke(plant_t *pl, int m)
{
    double rate = pl->wound_rate[m];
    int dir = rate > 1e-3 ? 1 : (rate < -1e-3 ? -1 : 0);
    if (dir == 0 || dir == pl->stroke_dir[m]) return;
    pl->stroke_dir[m] = dir;
    if (spread(pl) * pl->p.channel_mu_var > 0.0)
        pl->chan_off[m] = 1000.0 * pl->p.channel_mu_len_mm * prng_uniform(&pl->vrng);
}
