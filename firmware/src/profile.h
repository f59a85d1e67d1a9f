/*
 * The motion profiles the node makes itself (firmware_sim/profile.py): homing to a target and
 * the controlled stop. One call per control step; m, m/s, m/s^2, s.
 */
#ifndef LINK_PROFILE_H
#define LINK_PROFILE_H

#include <stdbool.h>

#include "real.h"

/** One step of a trapezoidal move toward `target`: speed <= `speed`, |dv/dt| <= `accel`;
 * updates position and velocity, true on arrival (then exactly at target, at rest). */
bool link_approach(real *position, real *velocity, real target, real speed, real accel, real dt);

/** One step of a stop at constant deceleration: the velocity falls to 0. */
void link_brake(real *position, real *velocity, real decel, real dt);

#endif
