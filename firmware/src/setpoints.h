/*
 * The setpoint buffer (firmware_sim/setpoints.py): time-stamped points of the leg's path,
 * checked for plausibility as they arrive and interpolated on the node's clock. The path runs
 * from the present knot through the buffered points; a point not later than the last one
 * replaces it and everything after it. Between two points the setpoint is the cubic Hermite
 * through their positions and velocities (or a straight line); at a point, the next segment's.
 */
#ifndef LINK_SETPOINTS_H
#define LINK_SETPOINTS_H

#include <stdbool.h>
#include <stdint.h>

#include "link_config.h"
#include "real.h"

/** Why a point was refused (LINK_TAKEN: it was not). */
enum link_refusal { LINK_TAKEN, LINK_LATE, LINK_AHEAD, LINK_FAST, LINK_JUMP, LINK_FULL };

struct link_point {
    int64_t t_us;  /* bus time */
    real p;        /* m */
    real v;        /* m/s */
};

/** What a real path allows: speed (m/s), acceleration (m/s^2), a slack on positions (m), how
 * far ahead of the clock a point may be (us). */
struct link_plausibility {
    real velocity;
    real acceleration;
    real jump;
    int64_t max_lead_us;
};

struct link_buffer {
    struct link_point points[LINK_BUFFER_MAX];  /* a ring: `count` points from `head` */
    uint16_t head;
    uint16_t count;
    uint16_t capacity;                          /* timing.buffer_points */
    bool cubic;
    struct link_plausibility limits;
    struct link_point knot;                     /* the present setpoint */
    int64_t last_us;                            /* bus time of the path's last point */
    bool received;                              /* a point arrived since the last start */
};

/** An empty buffer, the knot at 0 (its capacity, interpolation and limits are the node's to set:
 * link_configure). */
void link_buffer_init(struct link_buffer *buffer);

/** Hold `position` from bus time now_us, nothing buffered (ENABLE). */
void link_buffer_start(struct link_buffer *buffer, int64_t now_us, real position);

/** Buffer the point (t_us, p m, v m/s) received at bus time now_us, or say why not. */
enum link_refusal link_buffer_offer(struct link_buffer *buffer, int64_t t_us, real p, real v, int64_t now_us);

/** The path at bus time now_us (m, m/s, m/s^2); false when it has run dry (now is past the
 * last point). */
bool link_buffer_sample(struct link_buffer *buffer, int64_t now_us, real *p, real *v, real *a);

/** How far the path reaches beyond now_us (us, >= 0). */
int64_t link_buffer_lead(const struct link_buffer *buffer, int64_t now_us);

#endif
