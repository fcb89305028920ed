/* plant_internal.h - the plant's step functions, shared by plant*.c only. One tick
 * (plant_step in plant.c) runs them in this order. */
#ifndef HIL_SIM_PLANT_INTERNAL_H
#define HIL_SIM_PLANT_INTERNAL_H

#include "plant.h"

#define G_MM_S2 9806.65
#define G_N_PER_KG 9.80665
#define TWO_PI 6.283185307179586
#define DEG_TO_RAD 0.017453292519943295

/* plant_motor.c: bridge voltage -> rotor speed and angle; quadrature count */
void plant_motor_step(plant_t *pl, const plant_drive_t *d, int m);
void plant_encoder_step(plant_t *pl, int m);

/* plant_body.c: tendon tensions and body shortening; then shape, psi, chord, loads */
void plant_tendon_body_step(plant_t *pl);
void plant_shape_step(plant_t *pl);

/* plant_contact.c: lateral pressure slopes; plan-view motion for a chord change */
void plant_contact_gradients(plant_t *pl);
void plant_contact_step(plant_t *pl, const double rel[3]);

/* plant_plan.c: in-plane bending from the tendons' lateral offsets -> plan_dy, plan_dphi */
void plant_plan_init(plant_t *pl);
void plant_plan_step(plant_t *pl);

/* plant_vary.c: the trial-to-trial variation mechanisms, all scaled by p.spread */
void plant_vary_init(plant_t *pl);
double plant_channel_mu(const plant_t *pl, int m);   /* channel friction of tendon m now */
void plant_vary_stroke(plant_t *pl, int m);          /* tendon m's winding direction now */
double plant_seat_draw(plant_t *pl);                 /* a re-seated contact's friction factor */
double plant_psi_threshold(plant_t *pl, int m, bool soft_now); /* next crossing, rad */

#endif
