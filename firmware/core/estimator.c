/*
 * estimator.c - gravity vector -> contact angle (see estimator.h). No libm:
 * atan2 is a minimax polynomial (error < 0.001 deg).
 */
#include "estimator.h"

#define RAD_TO_DEG 57.29577951f

void estimator_reset(estimator_t *e)
{
    *e = (estimator_t){0};
    e->g2_ref = ESTIMATOR_G_REF_MG * ESTIMATOR_G_REF_MG;
    e->weight = 1.0f;
}

void estimator_set_rest(estimator_t *e, float rest_deg, float g2_ref)
{
    e->rest_deg = rest_deg;
    e->g2_ref = g2_ref > 0.0f ? g2_ref : ESTIMATOR_G_REF_MG * ESTIMATOR_G_REF_MG;
}

float estimator_gate_weight(const estimator_t *e, float n2)
{
    /* d = |a| - g_ref ~ (|a|^2 - g_ref^2) / (2 g_ref); g_ref ~ 1 g is good enough here */
    float d = (n2 - e->g2_ref) / (2.0f * ESTIMATOR_G_REF_MG);
    float ad = d < 0.0f ? -d : d;
    if (ad <= (float)ESTIMATOR_ACCEL_GATE_MG) {
        return 1.0f;
    }
    float r = (float)ESTIMATOR_ACCEL_GATE_MG / ad;
    return r * r;
}

void estimator_axes(uint8_t sensor_axes, int *u_axis, float *u_sign, int *w_axis, float *w_sign)
{
    sensor_axes &= 7u;
    *u_axis = (sensor_axes & 2u) ? 1 : 0;
    *u_sign = (sensor_axes & 1u) ? -1.0f : 1.0f;
    *w_axis = 2;
    *w_sign = (sensor_axes & 4u) ? -1.0f : 1.0f;
}

/* atan(z) for |z| <= 1, radians */
static float atan_unit(float z)
{
    float z2 = z * z;
    return z * (0.99997726f +
                z2 * (-0.33262347f + z2 * (0.19354346f + z2 * (-0.11643287f + z2 * (0.05265332f + z2 * -0.01172120f)))));
}

float estimator_angle_deg(float u, float w)
{
    float au = u < 0.0f ? -u : u;
    float aw = w < 0.0f ? -w : w;
    if (au == 0.0f && aw == 0.0f) {
        return 0.0f;
    }
    float a = au <= aw ? atan_unit(au / aw) : 1.57079633f - atan_unit(aw / au);
    if (w < 0.0f) {
        a = 3.14159265f - a;
    }
    if (u < 0.0f) {
        a = -a;
    }
    return a * RAD_TO_DEG;
}

static int32_t norm2(const int16_t mg[3])
{
    int32_t n2 = 0;
    for (int i = 0; i < 3; i++) {
        n2 += (int32_t)mg[i] * mg[i];
    }
    return n2;
}

static bool plausible(int32_t n2, float u, float w)
{
    if (n2 < ESTIMATOR_G_MIN_MG * ESTIMATOR_G_MIN_MG || n2 > ESTIMATOR_G_MAX_MG * ESTIMATOR_G_MAX_MG) {
        return false;
    }
    return u * u + w * w >= (float)(ESTIMATOR_PLANE_MIN_MG * ESTIMATOR_PLANE_MIN_MG);
}

bool estimator_update(estimator_t *e, const int16_t mg[3], uint8_t sensor_axes)
{
    int ua, wa;
    float us, ws;
    estimator_axes(sensor_axes, &ua, &us, &wa, &ws);
    float u = us * (float)mg[ua];
    float w = ws * (float)mg[wa];
    int32_t n2 = norm2(mg);
    e->samples++;
    e->n2 = (float)n2;
    if (!plausible(n2, u, w)) {
        e->implausible_total++;
        if (e->implausible_run < ESTIMATOR_IMPLAUSIBLE_RUN) {
            e->implausible_run++; /* capped: one plausible sample ends the fault */
        }
        return false;
    }
    if (e->implausible_run > 0) {
        e->implausible_run--;
    }
    if (!e->primed) {
        e->u = u;
        e->w = w;
        e->primed = true;
        e->weight = 1.0f;
    } else {
        e->weight = estimator_gate_weight(e, e->n2);
        if (e->weight < 1.0f) {
            e->gated_total++;
        }
        float a = ESTIMATOR_ALPHA * e->weight;
        e->u += a * (u - e->u);
        e->w += a * (w - e->w);
    }
    e->raw_deg = estimator_angle_deg(u, w);
    e->psi_abs_deg = estimator_angle_deg(e->u, e->w);
    return true;
}

bool estimator_faulty(const estimator_t *e)
{
    return e->implausible_run >= ESTIMATOR_IMPLAUSIBLE_RUN;
}

float estimator_psi(const estimator_t *e)
{
    return e->psi_abs_deg - e->rest_deg;
}
