/* Motion profiles: see profile.h. */
#include "profile.h"

bool link_approach(real *position, real *velocity, real target, real speed, real accel, real dt)
{
    real distance = target - *position;
    real reachable = real_sqrt((real)2.0 * accel * real_abs(distance));
    real wanted = reachable < speed ? reachable : speed;
    real dv = accel * dt;
    real v = *velocity;
    real step;

    if (distance < (real)0.0) {
        wanted = -wanted;
    }
    if (wanted > v + dv) {
        v += dv;
    } else if (wanted < v - dv) {
        v -= dv;
    } else {
        v = wanted;
    }
    step = v * dt;
    if ((real_abs(step) >= real_abs(distance) && (distance == (real)0.0 || (step > (real)0.0) == (distance > (real)0.0)))
        || (real_abs(distance) < (real)1e-9 && real_abs(v) <= dv)) {
        *position = target;
        *velocity = (real)0.0;
        return true;
    }
    *position = *position + step;
    *velocity = v;
    return false;
}

void link_brake(real *position, real *velocity, real decel, real dt)
{
    real dv = decel * dt;
    real v = *velocity;

    if (v > dv) {
        v -= dv;
    } else if (v < -dv) {
        v += dv;
    } else {
        v = (real)0.0;
    }
    *position = *position + v * dt;
    *velocity = v;
}
