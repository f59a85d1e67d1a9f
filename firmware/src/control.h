/*
 * The leg's position loop (firmware_sim/control.py): PID on the encoder reading with velocity
 * and acceleration feed-forward, anti-windup by conditional integration and an integrator
 * clamp, velocity and output saturation. The filtered encoder derivative doubles as the
 * velocity estimate the protections watch. Units: m, m/s, m/s^2, s.
 */
#ifndef LINK_CONTROL_H
#define LINK_CONTROL_H

#include <stdbool.h>

#include "link_config.h"
#include "real.h"

struct link_loop {
    /* gains and limits (link_loop_configure) */
    real inv_dt;     /* 1/s */
    real kp;         /* 1/s */
    real ki_dt;      /* ki x dt, 1/s */
    real kd;
    real kff;
    real kaff;       /* s */
    real vmax;       /* m/s */
    real umax;
    real ilim;       /* m/s */
    real iband;      /* m */
    real inv_vr;     /* s/m: 1 / the actuator's rated velocity */
    real alpha;      /* the velocity filter's gain per step */
    /* state */
    real velocity;   /* m/s, filtered derivative of the reading */
    real integral;   /* m/s */
    real error;      /* m */
    real last;       /* m, the previous reading */
    bool saturated;
};

/** A loop at rest on the reading `measured` (m), stepping every dt s. */
void link_loop_init(struct link_loop *loop, const struct link_config_control *control, double rated_velocity,
                    double dt, real measured);

/** New gains and limits, the loop's state untouched. */
void link_loop_configure(struct link_loop *loop, const struct link_config_control *control, double rated_velocity,
                         double dt);

/** Bumpless start at `measured`: no integral, no velocity history. */
void link_loop_reset(struct link_loop *loop, real measured);

/** Track the velocity estimate while not driving. */
void link_loop_observe(struct link_loop *loop, real measured);

/** One step: the drive command u in [-u_max, u_max] for the setpoint (m, m/s, m/s^2). */
real link_loop_update(struct link_loop *loop, real setpoint, real setpoint_velocity, real measured,
                      real setpoint_acceleration);

#endif
