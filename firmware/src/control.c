/* The position loop: see control.h. The gains are derived in double and stored as real. */
#include "control.h"

void link_loop_init(struct link_loop *loop, const struct link_config_control *control, double rated_velocity,
                    double dt, real measured)
{
    loop->velocity = (real)0.0;
    loop->integral = (real)0.0;
    loop->error = (real)0.0;
    loop->saturated = false;
    loop->last = measured;
    link_loop_configure(loop, control, rated_velocity, dt);
}

void link_loop_configure(struct link_loop *loop, const struct link_config_control *control, double rated_velocity,
                         double dt)
{
    loop->inv_dt = (real)(1.0 / dt);
    loop->kp = (real)control->kp;
    loop->ki_dt = (real)(control->ki * dt);
    loop->kd = (real)control->kd;
    loop->kff = (real)control->kff;
    loop->kaff = (real)control->kaff;
    loop->vmax = (real)control->max_velocity;
    loop->umax = (real)control->u_max;
    loop->ilim = (real)control->integral_limit;
    loop->iband = (real)control->integral_band;
    loop->inv_vr = (real)(1.0 / rated_velocity);
    loop->alpha = (real)(1.0 - exp(-dt / control->velocity_filter));
}

void link_loop_reset(struct link_loop *loop, real measured)
{
    loop->integral = (real)0.0;
    loop->error = (real)0.0;
    loop->saturated = false;
    loop->velocity = (real)0.0;
    loop->last = measured;
}

void link_loop_observe(struct link_loop *loop, real measured)
{
    loop->velocity = loop->velocity + ((measured - loop->last) * loop->inv_dt - loop->velocity) * loop->alpha;
    loop->last = measured;
}

real link_loop_update(struct link_loop *loop, real setpoint, real setpoint_velocity, real measured,
                      real setpoint_acceleration)
{
    real vel = loop->velocity;
    real e, v_cmd, u, integral;
    bool high, low;

    vel = vel + ((measured - loop->last) * loop->inv_dt - vel) * loop->alpha;
    loop->velocity = vel;
    loop->last = measured;
    e = setpoint - measured;
    loop->error = e;
    integral = loop->integral;
    v_cmd = loop->kp * e + integral + loop->kd * (setpoint_velocity - vel) + loop->kff * setpoint_velocity
            + loop->kaff * setpoint_acceleration;
    if (v_cmd > loop->vmax) {
        v_cmd = loop->vmax;
    } else if (v_cmd < -loop->vmax) {
        v_cmd = -loop->vmax;
    }
    u = v_cmd * loop->inv_vr;
    if (u > loop->umax) {
        u = loop->umax;
    } else if (u < -loop->umax) {
        u = -loop->umax;
    }
    high = v_cmd >= loop->vmax || u >= loop->umax;
    low = v_cmd <= -loop->vmax || u <= -loop->umax;
    if (-loop->iband < e && e < loop->iband && !((high && e > (real)0.0) || (low && e < (real)0.0))) {
        integral += loop->ki_dt * e;
        if (integral > loop->ilim) {
            integral = loop->ilim;
        } else if (integral < -loop->ilim) {
            integral = -loop->ilim;
        }
        loop->integral = integral;
    }
    loop->saturated = high || low;
    return u;
}
