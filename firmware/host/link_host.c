/* The host build's HAL and the calls of firmware_sim's C engine: see link_host.h. */
#include <string.h>

#include "hal.h"
#include "link_host.h"
#include "node.h"

static struct link_node nodes[LINK_HOST_SLOTS];
static struct link_host_frame outbox[LINK_HOST_OUTBOX];
static int32_t sent;

/* the step under way: its readings, flags and outputs by slot (NULL between steps) */
static const int32_t *step_readings;
static const uint8_t *step_flags;
static real *step_drive;
static uint8_t *step_hold;
static int32_t step_index;

static int32_t (*read_encoder)(int32_t slot);
static int32_t (*encoder_ok)(int32_t slot);

static int32_t slot_of(const struct link_node *node)
{
    return (int32_t)(node - nodes);
}

void hal_can_send(const struct link_node *node, uint16_t id, const uint8_t *data, uint8_t len)
{
    struct link_host_frame *frame;

    if (sent == LINK_HOST_OUTBOX) {
        sent++; /* one past full: link_host_sent reports the overflow */
    }
    if (sent > LINK_HOST_OUTBOX) {
        return;
    }
    frame = &outbox[sent++];
    frame->slot = slot_of(node);
    frame->id = id;
    frame->len = len;
    memcpy(frame->data, data, len);
}

void hal_note_state(const struct link_node *node, uint8_t from, uint8_t to)
{
    uint8_t data[2] = {from, to};
    hal_can_send(node, LINK_HOST_STATE, data, 2u);
}

void hal_note_fault(const struct link_node *node, uint16_t fresh)
{
    uint8_t data[8];
    uint64_t tick = (uint64_t)node->tick;
    int i;

    data[0] = (uint8_t)(fresh & 0xFFu);
    data[1] = (uint8_t)(fresh >> 8);
    for (i = 0; i < 6; i++) {
        data[2 + i] = (uint8_t)(tick >> (8 * i));
    }
    hal_can_send(node, LINK_HOST_FAULT, data, 8u);
}

int32_t hal_encoder_read(const struct link_node *node)
{
    return step_readings != NULL ? step_readings[step_index] : read_encoder(slot_of(node));
}

bool hal_encoder_ok(const struct link_node *node)
{
    return step_flags != NULL ? (step_flags[step_index] & LINK_HOST_ENCODER_OK) != 0u : encoder_ok(slot_of(node)) != 0;
}

void hal_actuator_drive(const struct link_node *node, real u)
{
    (void)node;
    step_drive[step_index] = u;
    step_hold[step_index] = 0u;
}

void hal_actuator_hold(const struct link_node *node)
{
    (void)node;
    step_drive[step_index] = (real)0.0;
    step_hold[step_index] = 1u;
}

uint32_t link_host_layout(void)
{
    return LINK_CONFIG_LAYOUT;
}

int32_t link_host_real_size(void)
{
    return (int32_t)sizeof(real);
}

void link_host_callbacks(int32_t (*read)(int32_t slot), int32_t (*ok)(int32_t slot))
{
    read_encoder = read;
    encoder_ok = ok;
}

const struct link_host_frame *link_host_outbox(void)
{
    return outbox;
}

int32_t link_host_init(int32_t slot, uint8_t node_id, const struct link_config *config, int32_t *broken)
{
    sent = 0;
    *broken = link_init(&nodes[slot], node_id, config);
    return sent;
}

int32_t link_host_frame(const int32_t *slots, int32_t count, uint32_t id, uint8_t flags, uint8_t dlc,
                     const uint8_t *data, int64_t since_us)
{
    struct link_frame frame;
    int32_t i;

    sent = 0;
    frame.id = id;
    frame.flags = flags;
    frame.dlc = dlc;
    memset(frame.data, 0, sizeof(frame.data));
    memcpy(frame.data, data, dlc < sizeof(frame.data) ? dlc : sizeof(frame.data));
    for (i = 0; i < count; i++) {
        link_on_frame(&nodes[slots[i]], &frame, since_us);
    }
    return sent;
}

int32_t link_host_step(const int32_t *slots, int32_t count, const int32_t *readings, const uint8_t *flags,
                       real *drive, uint8_t *hold)
{
    sent = 0;
    step_readings = readings;
    step_flags = flags;
    step_drive = drive;
    step_hold = hold;
    for (step_index = 0; step_index < count; step_index++) {
        if ((flags[step_index] & LINK_HOST_FROZEN) != 0u) {
            link_stall(&nodes[slots[step_index]]);
        } else {
            link_step(&nodes[slots[step_index]]);
        }
    }
    step_readings = NULL;
    step_flags = NULL;
    return sent;
}

int32_t link_host_step_held(const int32_t *slots, int32_t count, const int32_t *readings, const uint8_t *flags,
                            int32_t steps, uint8_t *held)
{
    static real drive; /* each step's command: a hold, by the caller's promise */
    static uint8_t hold;
    int32_t i, k;

    sent = 0;
    step_drive = &drive;
    step_hold = &hold;
    step_index = 0;
    for (i = 0; i < count; i++) {
        held[i] = 1u;
        step_flags = &flags[i];
        for (k = 0; k < steps; k++) {
            step_readings = &readings[i * steps + k];
            link_step(&nodes[slots[i]]);
            held[i] = (uint8_t)(held[i] & hold);
        }
    }
    step_readings = NULL;
    step_flags = NULL;
    return sent;
}

int32_t link_host_foreign(int32_t slot)
{
    sent = 0;
    link_foreign(&nodes[slot]);
    return sent;
}

int32_t link_host_internal_error(int32_t slot)
{
    sent = 0;
    link_internal_error(&nodes[slot]);
    return sent;
}

int32_t link_host_reboot(int32_t slot)
{
    sent = 0;
    link_sm_reboot(&nodes[slot].sm);
    return sent;
}

int64_t link_host_deferrable_steps(const int32_t *slots, int32_t count, int64_t most)
{
    int32_t i;

    for (i = 0; i < count && most > 0; i++) {
        int64_t steps = link_deferrable_steps(&nodes[slots[i]]);
        most = steps < most ? steps : most;
    }
    return most;
}

void link_host_view(int32_t slot, struct link_host_view *view)
{
    const struct link_node *node = &nodes[slot];
    int64_t now = link_bus_time(node);

    view->tick = node->tick;
    view->bus_time_us = now;
    view->lead_us = link_buffer_lead(&node->buffer, now);
    view->path_end_us = node->buffer.last_us;
    view->measured = node->measured;
    view->setpoint = node->setpoint;
    view->setpoint_velocity = node->setpoint_velocity;
    view->setpoint_acceleration = node->setpoint_acceleration;
    view->loop_velocity = node->loop.velocity;
    view->state = node->sm.state;
    view->clock_known = node->clock.known ? 1u : 0u;
    view->faults = node->sm.faults;
    memcpy(view->counters, node->counters, sizeof(view->counters));
    view->config = node->config;
}
