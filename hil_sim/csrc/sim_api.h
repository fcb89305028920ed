/*
 * sim_api.h - the C API of build/sim/libmanduca_sim.so (team BRIEF contract 5).
 *
 * The library holds ONE emulated robot per process (the firmware core has
 * static state): the real firmware (firmware/core + drivers) on the sim port
 * (firmware/ports/sim), against the plant (motors, tendons, body, friction,
 * pose) and register-level LIS3DH models (hil_sim/csrc).
 *
 * Lockstep: one tick = 1 ms of simulated time = plant step + port step
 * (UART bytes at the baud rate, I2C completion) + app_tick(). Simulated time
 * only moves inside sim_run(). Same params + seed + host bytes (written
 * between the same ticks) give a bit-identical trace.
 *
 * Units: SI-ish, named in each field (mm, deg, V, ohm, kg, s). Angles in the
 * API are degrees. Frames: +x rear -> front, +y robot's left, theta
 * anticlockwise seen from above; the world frame starts equal to the robot
 * frame (x = y = theta = 0, the robot's midpoint at the origin).
 *
 * Mechanism index m: 0 = mechanism 1 = rear = motor/PWM channel 0 = LIS3DH
 * 0x18; 1 = mechanism 2 = front = channel 1 = LIS3DH 0x19. Where a call takes
 * `mech`, it is this 0-based index (sim_set_param takes the protocol's 1-based
 * mech, see there).
 *
 * Return codes: 0 ok, negative = bad argument (SIM_E_*); nothing is changed
 * on error.
 */
#ifndef MANDUCA_SIM_API_H
#define MANDUCA_SIM_API_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SIM_API_VERSION 1
#define SIM_MECHS 2

#define SIM_OK 0
#define SIM_E_ARG (-1)     /* an argument is out of range / NULL */
#define SIM_E_STATE (-2)   /* sim_init was not called (or failed) */
#define SIM_E_PARAM (-3)   /* app_set_param refused the value */

/* ------------------------------------------------------------------ parameters */

enum sim_mech_type { SIM_MECH_VIRTUAL_GRIP = 0, SIM_MECH_DIRECTIONAL_FRICTION = 1 };

/* contact materials / pads; index into the friction tables */
enum sim_material {
    SIM_MAT_SOFT = 0,        /* virtual grip M1, TangoPlus pad */
    SIM_MAT_HARD = 1,        /* virtual grip M2, VeroClear edge */
    SIM_MAT_ROLLER_FREE = 2, /* directional friction, clutch free (rolling) */
    SIM_MAT_ROLLER_LOCKED = 3, /* directional friction, clutch locked (pad slides) */
    SIM_MAT_COUNT = 4
};

/* surfaces (the preset passes the coefficients; the names are for truth only) */
enum sim_surface { SIM_SURFACE_TABLE = 0, SIM_SURFACE_CARPET = 1, SIM_SURFACE_CUSTOM = 2 };

/* Everything the plant needs. sim_default_params() fills the paper's robot
 * (midline-S, virtual grip, table, 11 V) with the sources noted in plant.c;
 * a preset overrides fields. Doubles and ints only, so ctypes can mirror it. */
typedef struct {
    /* --- motor: RE10-class DC motor (per the Maxon RE 10 datasheet class) */
    double supply_v;           /* H-bridge supply voltage, V (paper: 10-14, 11 default) */
    double motor_r_ohm;        /* terminal resistance, ohm */
    double bridge_r_ohm;       /* H-bridge on-resistance (high + low side), ohm */
    double motor_kt_nm_a;      /* torque constant = back-EMF constant, N m/A (V s/rad) */
    double motor_j_kgm2;       /* rotor inertia, kg m^2 */
    double motor_noload_a;     /* no-load current (-> Coulomb friction torque), A */
    double motor_visc_nms;     /* viscous friction at the rotor, N m s/rad */
    double gear_ratio;         /* GP10 planetary reduction, motor turns per pulley turn */
    double gear_eff;           /* gearhead efficiency, 0..1 */
    double pulley_r_mm;        /* tendon pulley radius, mm */
    double encoder_cpr;        /* quadrature counts per MOTOR revolution (4x edges) */
    /* --- tendon */
    double tendon_k_n_mm;      /* tendon axial stiffness over its free length, N/mm */
    double tendon_offset_mm;   /* tendon below the body's neutral axis, mm (bending lever) */
    double channel_mu;         /* tendon / bowden channel friction (capstan) */
    /* --- body (TangoPlus, ribbed) and capsules */
    double body_len_mm;        /* 135 */
    double body_width_mm;      /* 60 */
    double attach_len_mm;      /* tendon attachment, along the length from its motor end: 85 */
    double d_mm;               /* attachment distance from the opposite edge: 4 / 30 / 56 */
    double exit_edge_mm;       /* tendon start: distance from its own edge, 4 */
    double body_ei_nmm2;       /* bending stiffness E*I of the body, N mm^2 */
    double body_relax_ms;      /* viscoelastic lag of the body shape, ms (0 = none) */
    double capsule_len_mm;     /* capsule from body end to its contact tip, mm */
    double mass_body_kg;
    double mass_capsule_kg;    /* one capsule incl. motor, gearhead, pulley */
    double motor_offset_mm;    /* lateral offset of the motor's mass in its capsule (+ = toward
                                  the capsule's tendon-exit edge side, mirrored at the front) */
    /* --- lateral normal-force gradient (paper: static stress analysis) */
    double grad_d_zero_mm;     /* d with zero gradient (paper: ~37) */
    double grad_extreme;       /* lateral pressure slope across a contact (1 = one edge just
                                  unloaded) of the extreme designs d = exit_edge and
                                  d = width - exit_edge, at grad_tension_n; linear in d between
                                  them and d_zero */
    double grad_tension_n;     /* tendon tension (motor side) of that slope, N; it is linear in
                                  the tension, as the linear static analysis */
    /* --- friction mechanisms, per mechanism */
    int mech_type[SIM_MECHS];  /* enum sim_mech_type */
    double psi_star_deg[SIM_MECHS]; /* capsule's critical angle: M1 -> M2 in contact */
    int preferred_dir[SIM_MECHS];   /* directional friction: 0 = the clutch is free while its
                                       tendon is tensioned, 1 = free while it relaxes
                                       (same meaning as the firmware's preferred_dir) */
    double tendon_travel_mm[SIM_MECHS]; /* firmware factory default (app_set_param) */
    /* --- surface: friction coefficient of each material on it */
    int surface;               /* enum sim_surface (label only) */
    double mu[SIM_MAT_COUNT];  /* static = kinetic (quasi-static), per material */
    double mu_lateral_df;      /* directional friction: sideways (rollers slide), any state */
    double mu_lat_ratio[2];    /* virtual grip: sideways / lengthwise friction of the [soft pad,
                                  hard edge] (friction tensor of a textured contact) */
    double mu_nap_ratio;       /* pile surfaces: friction sliding with the nap / against it
                                  (directional friction effect of pile fabrics; 1 = none) */
    double nap_dir_deg;        /* world direction the nap lies toward (sliding that way is
                                  easier), deg anticlockwise from the robot's start heading */
    double mu_var;             /* relative std of the surface's friction field (0..0.5) */
    double mu_var_len_mm;      /* correlation length of that field, mm */
    /* --- sensors */
    double accel_noise_g;      /* LIS3DH rms noise per sample, g */
    double accel_mount_err_deg;/* fixed mounting error per sensor, deg std (drawn from seed) */
    double i2c_hz;             /* bus clock for transfer timing, Hz (100e3 / 400e3) */
    /* --- link and board */
    double baud;               /* UART baud rate, bit/s, 10 bits per byte (921600) */
    double watchdog_ms;        /* hardware (IWDG) timeout without hal_watchdog_kick, ms */
    double brownout_ms;        /* how long an injected brownout holds the MCU in reset, ms */
    int apply_factory_defaults;/* 1: after every app_init, app_set_param mech_type, psi_star,
                                  preferred_dir, tendon_travel from this struct */
    /* --- in-plane (plan-view) compliance of the body: the tendon path's lateral offset
       bends the body in plan view (plant_plan.c) */
    double body_ei_plan_nmm2;  /* in-plane bending stiffness E*I_z of the body, N mm^2 */
    /* --- trial-to-trial variation (plant_vary.c); every one is scaled by `spread` */
    double spread;             /* 0 = deterministic plant, 1 = the default variation */
    double mu_end_var;         /* relative std of each capsule's own friction (pads and edges
                                  are never made alike), drawn once per robot (seed), 0..0.5 */
    double mu_seat_var;        /* relative std of a contact's friction each time it re-seats
                                  (material change / landing on a new spot), 0..0.5 */
    double psi_star_jitter_deg;/* std of the capsule's effective critical angle per crossing,
                                  deg (edge micro-geometry, pad compliance) */
    double channel_mu_var;     /* relative std of the channel friction along the tendon, 0..0.5 */
    double channel_mu_len_mm;  /* correlation length of that along the tendon's travel, mm */
    double backlash_deg;       /* gearhead backlash at its output, deg (dead band on reversal;
                                  mechanics, not scaled by spread) */
} sim_params_t;

/* ------------------------------------------------------------------ ground truth */

typedef struct {
    double t_s;                /* simulated time since sim_init, s (never resets) */
    double device_t_s;         /* device clock (hal_micros), s; restarts at a reset */
    double x_mm, y_mm, theta_deg;   /* pose of the robot's midpoint, world frame */
    double end_x_mm[SIM_MECHS];     /* contact points, world frame; [0] rear, [1] front */
    double end_y_mm[SIM_MECHS];
    double chord_mm;           /* distance between the two contact points */
    double psi_deg[SIM_MECHS]; /* true contact angle of each capsule (0 = flat) */
    double pull_mm[SIM_MECHS]; /* tendon wound on the pulley from rest (encoder/pulley) */
    double tension_n[SIM_MECHS];    /* tendon tension at the attachment */
    double duty[SIM_MECHS];    /* signed duty the bridge applies, -1..1, + winds */
    double current_a[SIM_MECHS];
    double motor_rad_s[SIM_MECHS];  /* motor shaft speed */
    int32_t encoder[SIM_MECHS];     /* counts as the firmware reads them */
    int material[SIM_MECHS];   /* enum sim_material in contact now */
    int slipping[SIM_MECHS];   /* 1 if that contact slid during the last tick */
    double normal_n[SIM_MECHS];/* normal load at each contact */
    double cop_mm[SIM_MECHS];  /* lateral centre of pressure of each contact (robot +y) */
    uint32_t faults;           /* SIM_FAULT_* bits active (injected) */
    uint32_t resets;           /* resets since sim_init (brownout + watchdog) */
    uint32_t reset_cause;      /* HAL_RESET_* of the last reset */
    uint64_t ticks;            /* ticks run since sim_init */
    uint32_t uart_rx_overruns; /* host bytes dropped because the device RX ring was full */
    uint32_t uart_tx_dropped;  /* device bytes dropped because the host did not read */
    uint32_t i2c_transfers;    /* I2C transfers completed (any result) */
    int led;                   /* status LED pin level */
} sim_truth_t;

/* ------------------------------------------------------------------ faults */

enum sim_inject_kind {
    SIM_INJ_ACCEL_NACK = 1,    /* mech: the LIS3DH stops acknowledging its address (value ignored) */
    SIM_INJ_ACCEL_STUCK = 2,   /* mech: its output registers freeze at the current sample */
    SIM_INJ_ACCEL_BIAS = 3,    /* mech, value = bias in g added to every axis of the sample */
    SIM_INJ_ACCEL_NOISE = 4,   /* mech, value = extra rms noise in g */
    SIM_INJ_ENCODER_LOSS = 5,  /* mech, value = fraction 0..1 of quadrature counts lost */
    SIM_INJ_MOTOR_STALL = 6,   /* mech: the gearhead output is jammed (value ignored) */
    SIM_INJ_BROWNOUT = 7,      /* supply dips: MCU held in reset for brownout_ms, then app_init
                                  with HAL_RESET_BROWNOUT; RAM, UART queues, encoders cleared */
    SIM_INJ_CLEAR = 8,         /* mech < 0: clear every fault; else that mechanism's faults */
    SIM_INJ_I2C_STUCK = 9,     /* the accelerometers' bus is stuck (a device holds SDA low);
                                  value = SCL clocks (1..9) after which it lets go, so the
                                  port's recovery frees it; 0 = held until SIM_INJ_CLEAR.
                                  Survives MCU resets */
    SIM_INJ_ENCODER_REVERSED = 10, /* mech: encoder A/B swapped, it counts backwards (value ignored) */
    SIM_INJ_MOTOR_REVERSED = 11,   /* mech: motor leads swapped, + duty unwinds (value ignored) */
};

#define SIM_FAULT_ACCEL_NACK(m)   (1u << (0 + 8 * (m)))
#define SIM_FAULT_ACCEL_STUCK(m)  (1u << (1 + 8 * (m)))
#define SIM_FAULT_ACCEL_BIAS(m)   (1u << (2 + 8 * (m)))
#define SIM_FAULT_ACCEL_NOISE(m)  (1u << (3 + 8 * (m)))
#define SIM_FAULT_ENCODER_LOSS(m) (1u << (4 + 8 * (m)))
#define SIM_FAULT_MOTOR_STALL(m)  (1u << (5 + 8 * (m)))
#define SIM_FAULT_ENCODER_REVERSED(m) (1u << (6 + 8 * (m)))
#define SIM_FAULT_MOTOR_REVERSED(m)   (1u << (7 + 8 * (m)))
#define SIM_FAULT_I2C_STUCK       (1u << 30)   /* the I2C bus is stuck */
#define SIM_FAULT_BROWNOUT        (1u << 31)   /* the MCU is being held in reset */

/* ------------------------------------------------------------------ calls */

/* Fill *p with the default robot (midline-S, virtual grip, table, 11 V). */
void sim_default_params(sim_params_t *p);

/* sizeof(sim_params_t) / sizeof(sim_truth_t): D2's ctypes mirror checks them. */
size_t sim_params_size(void);
size_t sim_truth_size(void);

/* (Re)start everything: plant at rest, flat, pose 0; sensors; port; then app_init() and,
 * if p->apply_factory_defaults, the factory defaults. Returns SIM_E_ARG on a bad param. */
int sim_init(const sim_params_t *p, uint64_t seed);

/* Run `ticks` ticks of 1 ms. Returns the number of ticks run (= ticks) or SIM_E_STATE. */
int64_t sim_run(uint32_t ticks);

/* Simulated time since sim_init, us (never resets; the device clock does, see truth). */
uint64_t sim_time_us(void);

/* Host -> device bytes. Queued on the wire; each tick moves baud/10/1000 bytes into the
 * device's RX ring. Returns bytes accepted (the wire queue holds SIM_WIRE_CAP). */
#define SIM_WIRE_CAP 65536
size_t sim_host_write(const uint8_t *buf, size_t len);

/* Device -> host bytes that have left the device's UART (at the baud rate).
 * Returns bytes copied (at most cap); the rest stay queued (up to SIM_WIRE_CAP). */
size_t sim_host_read(uint8_t *buf, size_t cap);

/* Ground truth now. */
int sim_truth(sim_truth_t *out);

/* Fault injection (enum sim_inject_kind); mech is 0/1 (or -1 for CLEAR all). */
int sim_inject(int kind, int mech, double value);

/* Change the surface mid-run: new friction coefficients (SIM_MAT_COUNT values, plus the
 * lateral directional-friction one) and a label (enum sim_surface). */
int sim_set_surface(int surface, const double mu[SIM_MAT_COUNT], double mu_lateral_df);

/* Supply voltage mid-run, V (the bridge's supply; 0 < v <= 30). */
int sim_set_supply(double volts);

/* Config storage file for hal_config_load/store (NULL or "" = RAM only: kept across
 * resets and brownouts, cleared by sim_init). Call before sim_init to load it at boot. */
int sim_set_config_path(const char *path);

/* Pass-through to app_set_param(param, mech, value) (protocol ids: CFG_*, mech 1..M or 0
 * for global). Returns 0 if the firmware accepted it, SIM_E_PARAM if not. */
int sim_set_param(uint8_t param, uint8_t mech, float value);

#ifdef __cplusplus
}
#endif

#endif /* MANDUCA_SIM_API_H */
