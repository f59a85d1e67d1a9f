/* The setpoint buffer: see setpoints.h. */
#include "setpoints.h"

static struct link_point *at(struct link_buffer *buffer, uint16_t index)
{
    return &buffer->points[(uint16_t)((buffer->head + index) % LINK_BUFFER_MAX)];
}

void link_buffer_init(struct link_buffer *buffer)
{
    buffer->head = 0u;
    buffer->count = 0u;
    buffer->knot.t_us = 0;
    buffer->knot.p = (real)0.0;
    buffer->knot.v = (real)0.0;
    buffer->last_us = 0;
    buffer->received = false;
}

void link_buffer_start(struct link_buffer *buffer, int64_t now_us, real position)
{
    buffer->count = 0u;
    buffer->knot.t_us = now_us;
    buffer->knot.p = position;
    buffer->knot.v = (real)0.0;
    buffer->last_us = now_us;
    buffer->received = false;
}

enum link_refusal link_buffer_offer(struct link_buffer *buffer, int64_t t_us, real p, real v, int64_t now_us)
{
    const struct link_plausibility *limits = &buffer->limits;
    const struct link_point *before;
    uint16_t kept = buffer->count;
    real dt;

    if (t_us <= now_us) {
        return LINK_LATE;
    }
    if (t_us > now_us + limits->max_lead_us) {
        return LINK_AHEAD;
    }
    if (v > limits->velocity || v < -limits->velocity) {
        return LINK_FAST;
    }
    while (kept > 0u && at(buffer, (uint16_t)(kept - 1u))->t_us >= t_us) {
        kept--;
    }
    before = kept > 0u ? at(buffer, (uint16_t)(kept - 1u)) : &buffer->knot;
    if (t_us <= before->t_us) {
        return LINK_LATE;
    }
    dt = (real)(t_us - before->t_us) * (real)1e-6; /* s */
    if (real_abs(p - before->p) > limits->velocity * dt + limits->jump
        || real_abs(v - before->v) > limits->acceleration * dt) {
        return LINK_JUMP;
    }
    if (kept == buffer->count && buffer->count >= buffer->capacity) {
        return LINK_FULL;
    }
    buffer->count = (uint16_t)(kept + 1u);
    at(buffer, kept)->t_us = t_us;
    at(buffer, kept)->p = p;
    at(buffer, kept)->v = v;
    buffer->last_us = t_us;
    buffer->received = true;
    return LINK_TAKEN;
}

bool link_buffer_sample(struct link_buffer *buffer, int64_t now_us, real *p, real *v, real *a)
{
    const struct link_point *next;
    real p0, v0, p1, v1, s, h, dp, ca, cb;

    while (buffer->count > 0u && at(buffer, 0u)->t_us <= now_us) {
        buffer->knot = *at(buffer, 0u);
        buffer->head = (uint16_t)((buffer->head + 1u) % LINK_BUFFER_MAX);
        buffer->count--;
    }
    if (buffer->count == 0u) {
        if (now_us > buffer->knot.t_us) {
            return false;
        }
        *p = buffer->knot.p;
        *v = buffer->knot.v;
        *a = (real)0.0;
        return true;
    }
    next = at(buffer, 0u);
    p0 = buffer->knot.p;
    v0 = buffer->knot.v;
    p1 = next->p;
    v1 = next->v;
    s = (real)(now_us - buffer->knot.t_us) / (real)(next->t_us - buffer->knot.t_us);
    h = (real)(next->t_us - buffer->knot.t_us) * (real)1e-6; /* s */
    if (!buffer->cubic) {
        real slope = (p1 - p0) / h;
        *p = p0 + slope * ((real)(now_us - buffer->knot.t_us) * (real)1e-6);
        *v = slope;
        *a = (real)0.0;
        return true;
    }
    /* the cubic Hermite on [t0, t1] through (p0, v0) and (p1, v1) */
    dp = p1 - p0;
    ca = (real)2.0 * (p0 - p1) + h * (v0 + v1);
    cb = (real)3.0 * dp - h * ((real)2.0 * v0 + v1);
    *p = p0 + s * (h * v0 + s * (cb + s * ca));
    *v = v0 + s * ((real)2.0 * cb + (real)3.0 * s * ca) / h;
    *a = ((real)2.0 * cb + (real)6.0 * s * ca) / (h * h);
    return true;
}

int64_t link_buffer_lead(const struct link_buffer *buffer, int64_t now_us)
{
    int64_t reach = buffer->last_us - now_us;
    return reach > 0 ? reach : 0;
}
