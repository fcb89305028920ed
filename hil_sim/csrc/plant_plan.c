/* plant_plan.c - in-plane (plan-view) compliance of the body.
 *
 * A tendon that runs off the body's midline compresses the body along a line that is
 * not the neutral axis, so besides bending it in side view (plant_body.c) it bends it
 * in plan view: at a section s the tendon carries T(s) at lateral offset y(s), the body
 * the opposite compression, so the in-plane moment is T(s) y(s) and the plan curvature
 * kappa(s) = T(s) y(s) / EI_z (the prestressed-beam result; a tendon on the right
 * (y < 0) shortens the right side and the body turns right along +s).
 *
 * The rear tendon's path runs from exit_edge off one edge at the rear end (y = -(w/2 -
 * exit_edge)) to d off the opposite edge at attach_len (y = w/2 - d) as a half-cosine S,
 * the front tendon is its image under the robot's 180-degree symmetry. The tension
 * falls along the channel from the motor side (T_m) to the attachment (T_a) by the
 * capstan: taken linear in s between the two. The I path (d = 56) runs 26 mm off the
 * midline along its whole length, the simple S (d = 4) crosses from one side to the
 * other, the midline S (d = 30) ends on the midline: each bends the body differently.
 *
 * Out come the front contact's lateral offset from the rear one (plan_dy) and the
 * relative yaw of the two capsules (plan_dphi), in the frame whose x axis bisects the
 * capsules' headings. The contact step imposes their change like the chord's.
 */
#include "plant_internal.h"

#include <math.h>

/* lateral position of the rear tendon at sigma (0 = its exit at the rear end) */
static double rear_path_y(const sim_params_t *p, double sigma)
{
    double y0 = -(0.5 * p->body_width_mm - p->exit_edge_mm), y1 = 0.5 * p->body_width_mm - p->d_mm;
    double u = sigma / p->attach_len_mm;
    return y0 + (y1 - y0) * 0.5 * (1.0 - cos(u * (TWO_PI / 2.0)));
}

void plant_plan_init(plant_t *pl)
{
    const sim_params_t *p = &pl->p;
    double L = p->body_len_mm, h = L / PLANT_PLAN_POINTS;
    for (int i = 0; i < PLANT_PLAN_POINTS; i++) pl->plan_path_y[i] = rear_path_y(p, (i + 0.5) * h);
    pl->plan_tension[0] = pl->plan_tension[1] = -1.0; /* solve at the first step */
}

/* tension of tendon m at sigma along its channel from the motor side */
static double tension_at(const plant_t *pl, int m, double sigma)
{
    double u = sigma / pl->p.attach_len_mm;
    return pl->tension_m[m] + (pl->tension_a[m] - pl->tension_m[m]) * u;
}

/* plan curvature at the midpoint of piece i (s = (i + 1/2) h from the rear end), 1/mm; the
 * front path at s is the rear path's image at L - s, the piece counted from the other end */
static double plan_kappa(const plant_t *pl, int i, double h)
{
    const sim_params_t *p = &pl->p;
    double a = p->attach_len_mm, L = p->body_len_mm, s = (i + 0.5) * h, k = 0.0;
    if (s <= a) k += tension_at(pl, 0, s) * pl->plan_path_y[i];
    if (s >= L - a) k -= tension_at(pl, 1, L - s) * pl->plan_path_y[PLANT_PLAN_POINTS - 1 - i];
    return k / p->body_ei_plan_nmm2;
}

void plant_plan_step(plant_t *pl)
{
    /* the shape follows the tensions: nothing to do while they hold */
    double key[2] = {pl->tension_a[0] + 3.0 * pl->tension_m[0], pl->tension_a[1] + 3.0 * pl->tension_m[1]};
    if (fabs(key[0] - pl->plan_tension[0]) < 1e-9 && fabs(key[1] - pl->plan_tension[1]) < 1e-9 &&
        pl->tension_a[0] == pl->plan_ta[0] && pl->tension_a[1] == pl->plan_ta[1])
        return;
    pl->plan_tension[0] = key[0];
    pl->plan_tension[1] = key[1];
    pl->plan_ta[0] = pl->tension_a[0];
    pl->plan_ta[1] = pl->tension_a[1];
    const sim_params_t *p = &pl->p;
    double L = p->body_len_mm, h = L / PLANT_PLAN_POINTS, phi = 0.0, y = 0.0;
    for (int i = 0; i < PLANT_PLAN_POINTS; i++) {
        double k = plan_kappa(pl, i, h);
        y += h * sin(phi + 0.5 * k * h);
        phi += k * h;
    }
    /* front tip relative to the rear tip in the rear capsule's frame, then in the frame
     * that bisects the two headings */
    double lc = p->capsule_len_mm, xr = L + 2.0 * lc, yr = y + lc * sin(phi);
    double c = cos(0.5 * phi), sn = sin(0.5 * phi);
    pl->plan_dy = -sn * xr + c * yr;
    pl->plan_dphi = phi;
}
