/* plant.h - the physics of the paper's robot (side view body + plan view pose).
 *
 * Two RE10-class motors with GP10 gearheads wind nylon tendons that run in
 * bowden-like channels through a soft TangoPlus body and bend it. The bent
 * body tilts the two end capsules (contact angle psi) and changes the distance
 * between their contact points (chord). The contacts stick or slide under
 * Coulomb friction (material in contact: virtual grip M1/M2 by psi vs psi*, or
 * a roller clutch free in one direction); the plan-view motion of the robot is
 * the quasi-static one: the rigid motion (u, v, omega) that minimises the
 * frictional dissipation for the imposed chord change (maximum-dissipation /
 * force balance of Coulomb contacts, as in quasi-static pushing). A lateral
 * normal-force gradient across each contact, whose sign and size follow the
 * tendon attachment distance d, turns sliding into yaw.
 *
 * It computes motion from mechanics only; it contains no reward or gait data.
 */
#ifndef HIL_SIM_PLANT_H
#define HIL_SIM_PLANT_H

#include <stdbool.h>
#include <stdint.h>

#include "prng.h"
#include "sim_api.h"

#define PLANT_DT_S 0.001
#define PLANT_CONTACT_ELEMS 8
#define PLANT_PLAN_POINTS 27

typedef struct {
    bool in1[SIM_MECHS], in2[SIM_MECHS]; /* H-bridge direction inputs */
    bool stby;                            /* bridge enabled */
    uint16_t pwm_permille[SIM_MECHS];
} plant_drive_t;

typedef struct {
    double theta_rad, omega;   /* motor shaft */
    double current_a, duty;
    int64_t count_true;        /* ideal quadrature count */
    int32_t count_read;        /* what the encoder interface counted (with losses) */
    double loss_fraction;
    bool stalled;              /* injected: gearhead jammed */
    bool leads_swapped;        /* injected: motor leads swapped (the bridge drives it backwards) */
    bool encoder_reversed;     /* injected: encoder A/B swapped (it counts backwards) */
} plant_motor_t;

typedef struct {
    sim_params_t p;
    prng_t rng;
    uint64_t seed;
    plant_motor_t motor[SIM_MECHS];
    /* tendons and body */
    double gear_out[SIM_MECHS];    /* gearhead output angle, rad (motor / ratio within the play) */
    double wound_mm[SIM_MECHS];    /* tendon wound on the pulley from rest */
    double wound_rate[SIM_MECHS];  /* mm/s */
    double s_mm[SIM_MECHS];        /* body shortening along each tendon path */
    double tension_a[SIM_MECHS];   /* tension at the attachment, N */
    double tension_m[SIM_MECHS];   /* tension at the motor (capstan), N */
    int tendon_mode[SIM_MECHS];    /* slack / stick / wind / release in the channel */
    double beta_plan;              /* plan-view wrap angle of each channel, rad */
    double kb[2][2];               /* body stiffness along the tendon coordinates, N/mm */
    /* shape */
    double phi0;                   /* rear capsule tilt = psi[0], rad */
    double psi[SIM_MECHS];         /* rad */
    double chord;                  /* mm, contact tip to contact tip */
    double normal[SIM_MECHS];      /* N */
    double alpha[SIM_MECHS];       /* normalised lateral pressure slope, -1..1 */
    int material[SIM_MECHS];
    bool slipping[SIM_MECHS];
    /* plan-view pose of the midpoint between the contacts (world) */
    double x, y, theta;
    double qhat[2][3];             /* warm start per sign of the chord change */
    double pending_dc;             /* chord change too small to solve yet, mm */
    double s_shaped[SIM_MECHS];    /* s the shape was last solved for */
    /* capsule accelerations for the accelerometers */
    double tip_x_prev[SIM_MECHS][2]; /* capsule position and velocity along robot x (lagged) */
    double acc_lp[SIM_MECHS];      /* its acceleration, mm/s^2 */
    double mount_pitch[SIM_MECHS], mount_roll[SIM_MECHS];
    /* plan view (plant_plan.c): the front contact relative to the rear one, in the frame
     * of the body's midpoint: lateral shear and relative yaw from in-plane bending */
    double plan_dy, plan_dphi;     /* mm, rad */
    double plan_path_y[PLANT_PLAN_POINTS]; /* the rear tendon's lateral offset along the body */
    double plan_tension[2], plan_ta[2];    /* the tensions the plan shape was solved for */
    double pending_rel[3];         /* relative motion too small to solve yet (dc, dy, dphi) */
    double ecc[SIM_MECHS];         /* lateral centre of pressure of each contact, mm */
    /* trial-to-trial variation (plant_vary.c) */
    prng_t vrng;                   /* its own generator: the other draws stay as they were */
    double seat[SIM_MECHS];        /* friction factor of each contact since it last re-seated */
    double end_mu[SIM_MECHS];      /* each capsule's own friction factor (this robot's make) */
    double psi_thr[SIM_MECHS];     /* effective critical angle of the next crossing, rad */
    double chan_off[SIM_MECHS];    /* where this stroke's channel-friction field starts, mm */
    int stroke_dir[SIM_MECHS];     /* +1 winding, -1 releasing, 0 not yet moved */
    uint64_t ticks;
} plant_t;

void plant_default_params(sim_params_t *p);
int plant_check_params(const sim_params_t *p);   /* 0 ok, else SIM_E_ARG */
void plant_init(plant_t *pl, const sim_params_t *p, uint64_t seed);

/* One 1 ms step with the bridge inputs the firmware set. */
void plant_step(plant_t *pl, const plant_drive_t *drv);

/* Specific force at capsule m's accelerometer, in the sensor's axes, g. The sensors
 * are mounted with +x toward the body's middle, +z up. */
void plant_accel_g(const plant_t *pl, int m, double out[3]);

/* Encoder hardware cleared (MCU reset): the count restarts at 0. */
void plant_encoder_reset(plant_t *pl);

/* Truth fields the plant knows. */
void plant_truth(const plant_t *pl, sim_truth_t *t);

/* Friction coefficient multiplier of the surface field at a world position (>0). */
double plant_surface_factor(const plant_t *pl, double x_mm, double y_mm);

#endif
