/*
 * The firmware's number type. The host build is double, so every value it computes is the
 * Python reference's (firmware_sim) to the bit; the target build (-DLINK_FLOAT32) is single
 * precision, the Cortex-M4F's FPU. Times are never reals: they are whole microseconds in
 * int64_t (clock.h).
 */
#ifndef LINK_REAL_H
#define LINK_REAL_H

#include <math.h>

#ifdef LINK_FLOAT32
typedef float real;
#define real_abs fabsf
#define real_exp expf
#define real_sqrt sqrtf
#define real_round nearbyintf
#else
typedef double real;
#define real_abs fabs
#define real_exp exp
#define real_sqrt sqrt
#define real_round nearbyint
#endif

/* real_round rounds halves to even (the default rounding mode), as Python's round() does. */

static inline real real_clamp(real value, real low, real high)
{
    return value < low ? low : (value > high ? high : value);
}

#endif
