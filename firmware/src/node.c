/* One link node: power-on, the 1 kHz step, the state changes' actions. See node.h. */
#include <string.h>

#include "config.h"
#include "frames.h"
#include "hal.h"
#include "profile.h"
#include "protect.h"

#define STANDSTILL_SPEED ((real)0.001) /* m/s, a stop ends once the measured speed is below this ... */
#define STOP_SETTLE_MAX 0.1            /* s, ... or this long after the settle time, whatever the speed */

/* Python's round() of a double: halves to even */
static int64_t ticks(double seconds, double dt)
{
    return (int64_t)nearbyint(seconds / dt);
}

static int64_t at_least_one(int64_t count)
{
    return count > 1 ? count : 1;
}

static double rated_velocity(const struct link_config *config)
{
    return config->actuator == LINK_ACTUATOR_HYDRAULIC ? config->hydraulic.rated_velocity
                                                        : config->ballscrew.rated_velocity;
}

static real reading(const struct link_node *node)
{
    return (real)hal_encoder_read(node) * node->resolution;
}

void link_configure(struct link_node *node)
{
    const struct link_config *config = &node->config;
    const struct link_config_limits *limits = &config->limits;
    const struct link_config_timing *timing = &config->timing;
    double dt = node->dt;
    struct link_plausibility plausible;

    link_loop_configure(&node->loop, &config->control, rated_velocity(config), dt);
    node->boot_ticks = at_least_one(ticks(timing->boot_time + (double)(node->node_id - 1) * timing->heartbeat_stagger, dt));
    node->heartbeat_ticks = at_least_one(ticks(timing->heartbeat_period, dt));
    node->diagnostic_ticks = at_least_one(ticks(timing->diagnostic_period, dt));
    node->diagnostic_delay_ticks = at_least_one(ticks(timing->heartbeat_stagger / 2.0, dt)); /* between two heartbeats */
    node->host_timeout_ticks = at_least_one(ticks(timing->host_heartbeat_timeout, dt));
    node->setpoint_timeout_ticks = at_least_one(ticks(timing->setpoint_timeout, dt));
    node->settle_ticks = ticks(timing->stop_settle, dt);
    node->settle_max_ticks = ticks(STOP_SETTLE_MAX, dt);
    node->window_ticks = at_least_one(ticks(limits->e2e_window, dt));
    node->e2e_limit = limits->e2e_error_limit;
    node->sync_steps = ticks(timing->sync_period, dt); /* one point per node per SYNC */
    node->fe_limit = (real)limits->following_error;
    node->v_limit = (real)limits->velocity;
    node->soft_min = (real)limits->stroke_min;
    node->soft_max = (real)limits->stroke_max;
    node->hard_min = (real)(limits->stroke_min - limits->overtravel);
    node->hard_max = (real)(limits->stroke_max + limits->overtravel);
    node->jump = (real)limits->encoder_jump;
    node->decel = (real)limits->deceleration;
    node->homing_speed = (real)limits->homing_speed;
    plausible.velocity = (real)limits->velocity;
    plausible.acceleration = (real)limits->setpoint_acceleration;
    plausible.jump = (real)limits->setpoint_jump;
    plausible.max_lead_us = (int64_t)nearbyint(timing->max_lead * 1e6);
    node->buffer.limits = plausible; /* what is buffered stays */
    node->buffer.capacity = (uint16_t)timing->buffer_points;
    node->buffer.cubic = timing->interpolation == LINK_INTERPOLATION_CUBIC;
}

/* the MCU's own state after a reset (the leg and its encoder stay where they are): the
 * configuration handed over at start, every timer and counter of the link afresh */
static void power_on(struct link_node *node)
{
    uint8_t kind;

    node->config = node->boot_config;
    node->tick = 0;
    for (kind = 0u; kind < LINK_RXS; kind++) {
        stewart_e2e_rx_init(&node->rx[kind], STEWART_E2E_MAX_DELTA);
    }
    memset(node->tx_alive, 0, sizeof(node->tx_alive));
    link_clock_init(&node->clock);
    node->setpoint = node->measured;
    node->setpoint_velocity = (real)0.0;
    node->setpoint_acceleration = (real)0.0;
    node->enabled_tick = 0;
    node->stream_started = false;
    node->host_seen = false;
    node->sync_seen = false;
    node->periodic = false;
    link_ticks_init(&node->refused, LINK_REFUSED_SLOTS);
    link_ticks_init(&node->valid, LINK_STREAM_SLOTS);
    memset(&node->diagnostic, 0, sizeof(node->diagnostic));
    node->stop_controlled = false;
    node->settle_left = 0;
    link_configure(node);
}

static void on_state_change(void *context, uint8_t old, uint8_t state)
{
    struct link_node *node = context;

    hal_note_state(node, old, state);
    if (old == LINK_BOOT && state != LINK_BOOT && !node->periodic) {
        /* booted, or stopped by an ESTOP or internal error while booting: the heartbeat starts */
        node->periodic = true;
        node->next_heartbeat = node->tick;
        node->next_diagnostic = node->tick + node->diagnostic_delay_ticks;
    }
    if (state == LINK_BOOT) {
        power_on(node);
    } else if (state == LINK_ENABLED && old == LINK_DISABLED) {
        node->measured = reading(node); /* a fresh reading to hold */
        link_loop_reset(&node->loop, node->measured);
        node->setpoint = node->measured;
        node->setpoint_velocity = (real)0.0;
        node->setpoint_acceleration = (real)0.0;
        link_buffer_start(&node->buffer, link_bus_time(node), node->measured);
        node->enabled_tick = node->tick;
        node->stream_started = false;
        link_ticks_init(&node->refused, LINK_REFUSED_SLOTS);
        link_ticks_init(&node->valid, LINK_STREAM_SLOTS);
    } else if (state == LINK_HOMING) {
        node->setpoint_velocity = (real)0.0;
    } else if (state == LINK_STOPPING) {
        node->stop_controlled = link_moving(old) && hal_encoder_ok(node);
        node->setpoint = node->measured;
        node->setpoint_velocity = node->loop.velocity;
        node->setpoint_acceleration = (real)0.0;
        node->settle_left = link_moving(old) ? node->settle_ticks : 0;
    } else if (state == LINK_ENABLED && old == LINK_HOMING) {
        node->setpoint_acceleration = (real)0.0;
        link_buffer_start(&node->buffer, link_bus_time(node), node->setpoint);
        node->enabled_tick = node->tick;
    }
}

int link_init(struct link_node *node, uint8_t node_id, const struct link_config *config)
{
    int broken = link_config_check(config);

    if (broken != LINK_CONFIG_OK) {
        return broken;
    }
    memset(node, 0, sizeof(*node));
    node->node_id = node_id;
    node->boot_config = *config;
    node->config = *config;
    node->dt = config->timing.control_period;
    node->dt_us = (int64_t)nearbyint(node->dt * 1e6); /* the node's clock counts whole microseconds */
    node->rdt = (real)node->dt;
    node->resolution = (real)config->encoder.resolution;
    link_sm_init(&node->sm, on_state_change, node);
    node->measured = reading(node);
    link_loop_init(&node->loop, &config->control, rated_velocity(config), node->dt, node->measured);
    link_buffer_init(&node->buffer);
    power_on(node);
    return LINK_CONFIG_OK;
}

int64_t link_bus_time(const struct link_node *node)
{
    return link_clock_now(&node->clock, node->tick * node->dt_us);
}

void link_emcy(struct link_node *node, uint16_t fresh)
{
    if (fresh != 0u) {
        hal_note_fault(node, fresh);
        link_send_emcy(node, fresh);
    }
}

void link_trip(struct link_node *node, uint16_t bits)
{
    link_emcy(node, link_sm_trip(&node->sm, bits));
}

void link_internal_error(struct link_node *node)
{
    link_emcy(node, link_sm_internal_error(&node->sm));
}

/* ENABLED: the setpoint is the buffered path at the end of this step; no first point within
 * setpoint_timeout, a dry buffer or a degraded stream trips (the stop starts from the present
 * setpoint and its speed) */
static void follow_path(struct link_node *node)
{
    struct link_buffer *buffer = &node->buffer;
    int64_t now = link_clock_now(&node->clock, (node->tick + 1) * node->dt_us);
    real p, v, a;
    int64_t reach;

    if (!buffer->received) {
        if (node->tick - node->enabled_tick >= node->setpoint_timeout_ticks) {
            link_trip(node, LINK_FAULT_SETPOINT_TIMEOUT);
        }
        return;
    }
    if (!link_buffer_sample(buffer, now, &p, &v, &a)) {
        node->counters[LINK_COUNT_BUFFER_DRY]++;
        link_trip(node, LINK_FAULT_SETPOINT_TIMEOUT);
        return;
    }
    if (node->refused.count > node->e2e_limit && link_stream_degraded(node)) {
        link_trip(node, LINK_FAULT_E2E_ERRORS);
        return;
    }
    node->setpoint = p;
    node->setpoint_velocity = v;
    node->setpoint_acceleration = a;
    reach = buffer->last_us - now; /* the buffer's lead, >= 0 while the path lasts */
    if (!node->diagnostic.lead_min_known || reach < node->diagnostic.lead_min_us) {
        node->diagnostic.lead_min_known = true;
        node->diagnostic.lead_min_us = reach;
    }
}

/* the position loop on the present setpoint, and the protections that watch it */
static void drive(struct link_node *node, real measured, real last)
{
    real u = link_loop_update(&node->loop, node->setpoint, node->setpoint_velocity, measured,
                              node->setpoint_acceleration);
    uint16_t bits = link_drive_faults(node, measured, last);

    hal_actuator_drive(node, u);
    if (bits != 0u) {
        link_trip(node, bits);
    }
}

static void hold(struct link_node *node, real measured)
{
    link_loop_observe(&node->loop, measured);
    hal_actuator_hold(node);
}

/* STOPPING: brake the setpoint at `deceleration`, hold it stop_settle and until the leg is at
 * standstill (at most STOP_SETTLE_MAX longer), then close the valve */
static void stop_step(struct link_node *node, real measured)
{
    if (node->stop_controlled) {
        if (node->setpoint_velocity != (real)0.0) {
            real before = node->setpoint_velocity;
            link_brake(&node->setpoint, &node->setpoint_velocity, node->decel, node->rdt);
            hal_actuator_drive(node, link_loop_update(&node->loop, node->setpoint, node->setpoint_velocity, measured,
                                                      (node->setpoint_velocity - before) / node->rdt));
            return;
        }
        node->settle_left--;
        if (node->settle_left >= 0
            || (real_abs(node->loop.velocity) > STANDSTILL_SPEED && node->settle_left > -node->settle_max_ticks)) {
            hal_actuator_drive(node, link_loop_update(&node->loop, node->setpoint, (real)0.0, measured, (real)0.0));
            return;
        }
    } else if (node->settle_left > 0) {
        node->settle_left--;
        hold(node, measured);
        return;
    }
    hold(node, measured);
    link_sm_stopped(&node->sm);
}

static void periodic(struct link_node *node)
{
    if (node->tick >= node->next_heartbeat) {
        node->next_heartbeat += node->heartbeat_ticks;
        link_send_heartbeat(node);
    }
    if (node->tick >= node->next_diagnostic) {
        node->next_diagnostic += node->diagnostic_ticks;
        link_send_diagnostic(node);
    }
}

void link_step(struct link_node *node)
{
    real measured = reading(node);
    real last = node->measured;
    uint8_t state = node->sm.state;

    node->measured = measured;
    if (link_moving(state)) {
        if (state == LINK_ENABLED) {
            follow_path(node);
        } else {
            real before = node->setpoint_velocity;
            bool arrived = link_approach(&node->setpoint, &node->setpoint_velocity, (real)0.0, node->homing_speed,
                                         node->decel, node->rdt);
            node->setpoint_acceleration = (node->setpoint_velocity - before) / node->rdt;
            if (arrived) {
                link_sm_homing_done(&node->sm);
            }
        }
        if (node->sm.state == LINK_STOPPING) { /* the path ran dry: the stop has begun */
            stop_step(node, measured);
        } else {
            drive(node, measured, last);
        }
        node->tick++;
        if (!node->host_seen || node->tick - node->host_tick >= node->host_timeout_ticks) {
            link_trip(node, LINK_FAULT_HOST_HEARTBEAT_TIMEOUT);
        }
    } else {
        if (state == LINK_STOPPING) {
            stop_step(node, measured);
        } else {
            hold(node, measured);
        }
        node->tick++;
        if (state == LINK_BOOT && node->tick >= node->boot_ticks) {
            link_sm_boot_done(&node->sm); /* the state change starts the heartbeat */
        }
    }
    if (node->periodic && (node->tick >= node->next_heartbeat || node->tick >= node->next_diagnostic)) {
        periodic(node);
    }
}

void link_stall(struct link_node *node)
{
    node->tick++;
}

int64_t link_deferrable_steps(const struct link_node *node)
{
    uint8_t state = node->sm.state;
    int64_t due;

    if (link_moving(state) || state == LINK_STOPPING) {
        return 0;
    }
    if (state == LINK_BOOT) {
        due = node->boot_ticks;
    } else {
        due = node->next_heartbeat < node->next_diagnostic ? node->next_heartbeat : node->next_diagnostic;
    }
    return due - node->tick - 1 > 0 ? due - node->tick - 1 : 0;
}
