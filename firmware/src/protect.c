/* Protections: see protect.h. */
#include "hal.h"
#include "protect.h"

void link_ticks_init(struct link_ticks *ticks, uint16_t size)
{
    ticks->head = 0u;
    ticks->count = 0u;
    ticks->size = size;
}

void link_ticks_add(struct link_ticks *ticks, int64_t tick)
{
    if (ticks->count == ticks->size) {
        ticks->head = (uint16_t)((ticks->head + 1u) % ticks->size);
        ticks->count--;
    }
    ticks->at[(ticks->head + ticks->count) % ticks->size] = tick;
    ticks->count++;
}

void link_ticks_expire(struct link_ticks *ticks, int64_t oldest)
{
    while (ticks->count > 0u && ticks->at[ticks->head] <= oldest) {
        ticks->head = (uint16_t)((ticks->head + 1u) % ticks->size);
        ticks->count--;
    }
}

uint16_t link_active_causes(const struct link_node *node)
{
    uint16_t causes = 0u;
    int64_t timeout = node->host_timeout_ticks;

    if (!node->host_seen || node->tick - node->host_tick >= timeout || !node->sync_seen
        || node->tick - node->sync_tick >= timeout || !node->clock.known) {
        causes |= LINK_FAULT_HOST_HEARTBEAT_TIMEOUT;
    }
    if (!hal_encoder_ok(node)) {
        causes |= LINK_FAULT_ENCODER;
    }
    if (!(node->hard_min <= node->measured && node->measured <= node->hard_max)) {
        causes |= LINK_FAULT_STROKE_LIMIT;
    }
    return causes;
}

uint16_t link_drive_faults(const struct link_node *node, real measured, real last)
{
    uint16_t bits = 0u;

    if (real_abs(node->setpoint - measured) > node->fe_limit) {
        bits |= LINK_FAULT_FOLLOWING_ERROR;
    }
    if (real_abs(node->loop.velocity) > node->v_limit) {
        bits |= LINK_FAULT_VELOCITY_LIMIT;
    }
    if (measured > node->hard_max || measured < node->hard_min) {
        bits |= LINK_FAULT_STROKE_LIMIT;
    }
    if (!hal_encoder_ok(node) || real_abs(measured - last) > node->jump) {
        bits |= LINK_FAULT_ENCODER;
    }
    return bits;
}

bool link_stream_degraded(struct link_node *node)
{
    int64_t span;

    link_ticks_expire(&node->refused, node->tick - node->window_ticks);
    link_ticks_expire(&node->valid, node->tick - node->window_ticks);
    if (node->refused.count <= node->e2e_limit || !node->stream_started) {
        return false;
    }
    span = node->tick - node->stream_tick < node->window_ticks ? node->tick - node->stream_tick : node->window_ticks;
    return 2 * (int64_t)node->valid.count * node->sync_steps < span;
}
