/* The frame handler and the frames a node sends: see frames.h and protocol/SPEC.md. */
#include <string.h>

#include "config.h"
#include "frames.h"
#include "hal.h"
#include "protect.h"
#include "stewart.h"

/* the id of a per-node frame kind for `node`, from the generated node-1 id */
#define NODE_ID(kind_1_id, node) ((uint32_t)(kind_1_id) - 1u + (node))

/* why a frame is refused, as firmware_sim counts it (dropped_<reason>) */
enum refusal { BAD_FRAME, WRONG_DLC, BAD_CRC, OUT_OF_RANGE, ALIVE, IMPLAUSIBLE };

static const uint8_t DROPPED[] = {
    [BAD_FRAME] = LINK_COUNT_DROPPED_BAD_FRAME,
    [WRONG_DLC] = LINK_COUNT_DROPPED_WRONG_DLC,
    [BAD_CRC] = LINK_COUNT_DROPPED_BAD_CRC,
    [OUT_OF_RANGE] = LINK_COUNT_DROPPED_OUT_OF_RANGE,
    [ALIVE] = LINK_COUNT_DROPPED_ALIVE,
    [IMPLAUSIBLE] = LINK_COUNT_DROPPED_IMPLAUSIBLE,
};
static const uint8_t REFUSED[] = {
    [LINK_LATE] = LINK_COUNT_REFUSED_LATE,
    [LINK_AHEAD] = LINK_COUNT_REFUSED_AHEAD,
    [LINK_FAST] = LINK_COUNT_REFUSED_FAST,
    [LINK_JUMP] = LINK_COUNT_REFUSED_JUMP,
    [LINK_FULL] = LINK_COUNT_REFUSED_FULL,
};
/* the per-node kinds' node-1 ids, less 1: with the broadcast ones, every id the protocol uses */
static const uint32_t PER_NODE_BASES[] = {
    STEWART_EMCY_1_FRAME_ID - 1u,        STEWART_SETPOINT_1_FRAME_ID - 1u, STEWART_STATUS_1_FRAME_ID - 1u,
    STEWART_COMMAND_1_FRAME_ID - 1u,     STEWART_COMMAND_ACK_1_FRAME_ID - 1u,
    STEWART_DIAGNOSTIC_1_FRAME_ID - 1u,  STEWART_PARAM_REPLY_1_FRAME_ID - 1u,
    STEWART_PARAM_REQUEST_1_FRAME_ID - 1u, STEWART_HEARTBEAT_1_FRAME_ID - 1u,
};

static int32_t scaled(real value, double scale)
{
    return (int32_t)real_round(value / (real)scale);
}

static uint8_t next_alive(struct link_node *node, enum link_tx kind)
{
    uint8_t alive = node->tx_alive[kind];

    node->tx_alive[kind] = stewart_e2e_next_alive(alive);
    return alive;
}

/* CRC into byte 0 (packed as 0), then onto the bus */
static void send_protected(struct link_node *node, uint32_t id, uint8_t *data, uint8_t len)
{
    data[0] = stewart_e2e_crc((uint16_t)id, data, len);
    hal_can_send(node, (uint16_t)id, data, len);
}

uint8_t link_fault_code(uint16_t faults)
{
    uint8_t index = 0u;

    if (faults == 0u) {
        return 0u;
    }
    while ((faults & (1u << index)) == 0u) {
        index++;
    }
    return index + 1u < 15u ? (uint8_t)(index + 1u) : 15u;
}

void link_send_status(struct link_node *node)
{
    struct stewart_status_1_t status = {0};
    uint8_t data[STEWART_STATUS_1_LENGTH];
    uint8_t state = node->sm.state;
    real error = (link_moving(state) || state == LINK_STOPPING) ? node->setpoint - node->measured : (real)0.0;

    status.alive = next_alive(node, LINK_TX_STATUS);
    status.state = state;
    status.position = scaled(real_clamp(node->measured, (real)LINK_STATUS_POSITION_LOW, (real)LINK_STATUS_POSITION_HIGH),
                             LINK_STATUS_POSITION_SCALE);
    status.velocity = (int16_t)scaled(
        real_clamp(node->loop.velocity, (real)LINK_STATUS_VELOCITY_LOW, (real)LINK_STATUS_VELOCITY_HIGH),
        LINK_STATUS_VELOCITY_SCALE);
    status.following_error = (int16_t)scaled(
        real_clamp(error, (real)LINK_STATUS_FOLLOWING_ERROR_LOW, (real)LINK_STATUS_FOLLOWING_ERROR_HIGH),
        LINK_STATUS_FOLLOWING_ERROR_SCALE);
    status.fault = link_fault_code(node->sm.faults);
    stewart_status_1_pack(data, &status, sizeof(data));
    send_protected(node, NODE_ID(STEWART_STATUS_1_FRAME_ID, node->node_id), data, sizeof(data));
}

void link_send_heartbeat(struct link_node *node)
{
    struct stewart_heartbeat_1_t beat = {0};
    uint8_t data[STEWART_HEARTBEAT_1_LENGTH];

    beat.alive = next_alive(node, LINK_TX_HEARTBEAT);
    beat.state = node->sm.state;
    beat.version = LINK_PROTOCOL_VERSION;
    beat.faults = node->sm.faults;
    beat.uptime = (uint32_t)(((node->tick * node->dt_us + 5000) / 10000) % (1 << 24)); /* 10 ms counts */
    stewart_heartbeat_1_pack(data, &beat, sizeof(data));
    send_protected(node, NODE_ID(STEWART_HEARTBEAT_1_FRAME_ID, node->node_id), data, sizeof(data));
}

static uint8_t saturated(int64_t count)
{
    return count > 255 ? 255u : (uint8_t)count;
}

/* a time of >= 0 us in whole ms, halves up */
static int64_t ms(int64_t us)
{
    return (us + 500) / 1000;
}

void link_send_diagnostic(struct link_node *node)
{
    struct stewart_diagnostic_1_t report = {0};
    struct link_diagnostic *diagnostic = &node->diagnostic;
    uint8_t data[STEWART_DIAGNOSTIC_1_LENGTH];
    int64_t lead = 0;

    if (node->clock.known && node->sm.state == LINK_ENABLED) {
        lead = ms(link_buffer_lead(&node->buffer, link_bus_time(node)));
    }
    report.bad_crc = saturated(diagnostic->bad_crc);
    report.bad_counter = saturated(diagnostic->bad_counter);
    report.implausible = saturated(diagnostic->implausible);
    report.malformed = saturated(diagnostic->malformed);
    report.foreign = saturated(diagnostic->foreign);
    report.lead = saturated(lead);
    report.lead_min = saturated(diagnostic->lead_min_known ? ms(diagnostic->lead_min_us) : lead);
    report.sync_gap = saturated(diagnostic->sync_gap_ms);
    stewart_diagnostic_1_pack(data, &report, sizeof(data));
    hal_can_send(node, (uint16_t)NODE_ID(STEWART_DIAGNOSTIC_1_FRAME_ID, node->node_id), data, sizeof(data));
    memset(diagnostic, 0, sizeof(*diagnostic));
}

void link_send_emcy(struct link_node *node, uint16_t fresh)
{
    struct stewart_emcy_1_t emcy = {0};
    uint8_t data[STEWART_EMCY_1_LENGTH];

    emcy.alive = next_alive(node, LINK_TX_EMCY);
    emcy.state = node->sm.state;
    emcy.fault = fresh;
    emcy.faults = node->sm.faults;
    emcy.position = (int16_t)scaled(
        real_clamp(node->measured, (real)LINK_STATUS_POSITION_LOW, (real)LINK_STATUS_POSITION_HIGH),
        LINK_EMCY_POSITION_SCALE);
    stewart_emcy_1_pack(data, &emcy, sizeof(data));
    send_protected(node, NODE_ID(STEWART_EMCY_1_FRAME_ID, node->node_id), data, sizeof(data));
}

static void send_ack(struct link_node *node, uint8_t command, uint8_t sequence, uint8_t result)
{
    struct stewart_command_ack_1_t ack = {0};
    uint8_t data[STEWART_COMMAND_ACK_1_LENGTH];

    ack.alive = next_alive(node, LINK_TX_ACK);
    ack.result = result;
    ack.command = command;
    ack.sequence = sequence;
    ack.state = node->sm.state;
    ack.causes = node->sm.blocking;
    stewart_command_ack_1_pack(data, &ack, sizeof(data));
    send_protected(node, NODE_ID(STEWART_COMMAND_ACK_1_FRAME_ID, node->node_id), data, sizeof(data));
}

static void send_param_reply(struct link_node *node, uint8_t param, uint8_t write, uint8_t result, double value)
{
    struct stewart_param_reply_1_t reply = {0};
    uint8_t data[STEWART_PARAM_REPLY_1_LENGTH];

    reply.alive = next_alive(node, LINK_TX_PARAM);
    reply.write = write;
    reply.param = param;
    reply.result = result;
    reply.value = (float)value;
    stewart_param_reply_1_pack(data, &reply, sizeof(data));
    send_protected(node, NODE_ID(STEWART_PARAM_REPLY_1_FRAME_ID, node->node_id), data, sizeof(data));
}

/* -- receiving ------------------------------------------------------------------------------ */

/* a frame that failed its checks: counted, nothing else (refused setpoint frames also feed
 * the degraded-stream window) */
static void refuse(struct link_node *node, enum refusal why, bool setpoint)
{
    struct link_diagnostic *diagnostic = &node->diagnostic;

    node->counters[LINK_COUNT_DROPPED]++;
    node->counters[DROPPED[why]]++;
    if (why == BAD_CRC) {
        diagnostic->bad_crc++;
    } else if (why == ALIVE) {
        diagnostic->bad_counter++;
    } else if (why == IMPLAUSIBLE) {
        diagnostic->implausible++;
    } else {
        diagnostic->malformed++;
    }
    if (setpoint) {
        link_ticks_add(&node->refused, node->tick);
    }
}

/* the codec's checks before unpacking: frame type, DLC, CRC (in that order) */
static bool intact(struct link_node *node, const struct link_frame *frame, uint8_t length, bool setpoint)
{
    if ((frame->flags & (LINK_FRAME_REMOTE | LINK_FRAME_ERROR | LINK_FRAME_FD)) != 0u) {
        refuse(node, BAD_FRAME, setpoint);
        return false;
    }
    if (frame->dlc != length) {
        refuse(node, WRONG_DLC, setpoint);
        return false;
    }
    if (frame->data[0] != stewart_e2e_crc((uint16_t)frame->id, frame->data, length)) {
        refuse(node, BAD_CRC, setpoint);
        return false;
    }
    return true;
}

/* the alive counter (a frame that passed every other check), then the count by kind */
static bool fresh(struct link_node *node, enum link_rx kind, uint8_t alive, uint8_t counter, bool setpoint)
{
    if (!stewart_e2e_accepted(stewart_e2e_rx_check(&node->rx[kind], alive))) {
        refuse(node, ALIVE, setpoint);
        return false;
    }
    node->counters[counter]++;
    return true;
}

static void on_estop(struct link_node *node, const struct link_frame *frame)
{
    struct stewart_estop_t estop;

    if (!intact(node, frame, STEWART_ESTOP_LENGTH, false)) {
        return;
    }
    stewart_estop_unpack(&estop, frame->data, STEWART_ESTOP_LENGTH);
    if (!stewart_estop_alive_is_in_range(estop.alive) || !stewart_estop_reason_is_in_range(estop.reason)) {
        refuse(node, OUT_OF_RANGE, false);
        return;
    }
    node->counters[LINK_COUNT_RX_ESTOP]++; /* obeyed whatever its alive counter: stopping is safe */
    link_emcy(node, link_sm_estop(&node->sm));
}

static void on_sync(struct link_node *node, const struct link_frame *frame, int64_t arrival_us)
{
    struct stewart_sync_t sync;

    if (!intact(node, frame, STEWART_SYNC_LENGTH, false)) {
        return;
    }
    stewart_sync_unpack(&sync, frame->data, STEWART_SYNC_LENGTH);
    if (!stewart_sync_alive_is_in_range(sync.alive) || !stewart_sync_time_is_in_range(sync.time)) {
        refuse(node, OUT_OF_RANGE, false);
        return;
    }
    if (!fresh(node, LINK_RX_SYNC, sync.alive, LINK_COUNT_RX_SYNC, false)) {
        return;
    }
    if (node->sync_seen) {
        int64_t gap = ms((node->tick - node->sync_tick) * node->dt_us);
        if (gap > node->diagnostic.sync_gap_ms) {
            node->diagnostic.sync_gap_ms = gap;
        }
    }
    node->sync_seen = true;
    node->sync_tick = node->tick;
    link_clock_sync(&node->clock, sync.time, arrival_us, link_moving(node->sm.state));
    link_send_status(node);
}

static void on_setpoint(struct link_node *node, const struct link_frame *frame, int64_t arrival_us)
{
    struct stewart_setpoint_1_t point;
    enum link_refusal refusal;
    int64_t now;
    real position;

    if (!intact(node, frame, STEWART_SETPOINT_1_LENGTH, true)) {
        return;
    }
    stewart_setpoint_1_unpack(&point, frame->data, STEWART_SETPOINT_1_LENGTH);
    if (!stewart_setpoint_1_alive_is_in_range(point.alive) || !stewart_setpoint_1_time_is_in_range(point.time)
        || !stewart_setpoint_1_position_is_in_range(point.position)
        || !stewart_setpoint_1_velocity_is_in_range(point.velocity)) {
        refuse(node, OUT_OF_RANGE, true);
        return;
    }
    if (!fresh(node, LINK_RX_SETPOINT, point.alive, LINK_COUNT_RX_SETPOINT, true)) {
        return;
    }
    if (node->sm.state != LINK_ENABLED) {
        node->counters[LINK_COUNT_SETPOINTS_IGNORED]++; /* only a node that follows setpoints buffers them */
        return;
    }
    if (!node->clock.known) {
        refuse(node, IMPLAUSIBLE, true); /* no time base: no SYNC seen yet */
        return;
    }
    now = link_clock_now(&node->clock, arrival_us);
    position = (real)point.position * (real)LINK_SETPOINT_POSITION_SCALE;
    if (!(node->soft_min <= position && position <= node->soft_max)) {
        link_trip(node, LINK_FAULT_STROKE_LIMIT);
        return;
    }
    refusal = link_buffer_offer(&node->buffer, link_unwrap(point.time, now), position,
                                (real)point.velocity * (real)LINK_SETPOINT_VELOCITY_SCALE, now);
    if (refusal != LINK_TAKEN) {
        node->counters[REFUSED[refusal]]++;
        refuse(node, IMPLAUSIBLE, true);
        return;
    }
    if (node->valid.count == 0u && !node->stream_started) {
        node->stream_started = true;
        node->stream_tick = node->tick;
    }
    link_ticks_add(&node->valid, node->tick);
    link_ticks_expire(&node->valid, node->tick - node->window_ticks);
}

static void on_command(struct link_node *node, const struct link_frame *frame)
{
    struct stewart_command_1_t command;
    uint16_t causes = 0u;
    uint8_t result;

    if (!intact(node, frame, STEWART_COMMAND_1_LENGTH, false)) {
        return;
    }
    stewart_command_1_unpack(&command, frame->data, STEWART_COMMAND_1_LENGTH);
    if (!stewart_command_1_alive_is_in_range(command.alive) || !stewart_command_1_command_is_in_range(command.command)) {
        refuse(node, OUT_OF_RANGE, false);
        return;
    }
    if (!fresh(node, LINK_RX_COMMAND, command.alive, LINK_COUNT_RX_COMMAND, false)) {
        return;
    }
    if (command.command == LINK_ENABLE || command.command == LINK_CLEAR_FAULT) {
        causes = link_active_causes(node);
    }
    result = (uint8_t)link_sm_command(&node->sm, command.command, causes);
    if (result != LINK_ACCEPTED) {
        node->counters[LINK_COUNT_REJECTED_COMMANDS]++;
    }
    send_ack(node, command.command, command.sequence, result);
}

/* ParamResult (protocol/enums.py) */
enum { PARAM_OK, PARAM_UNKNOWN, PARAM_READ_ONLY, PARAM_OUT_OF_RANGE, PARAM_WRONG_STATE };

static void on_param(struct link_node *node, const struct link_frame *frame)
{
    struct stewart_param_request_1_t request;
    const struct link_param *param;
    struct link_config changed;
    uint8_t result = PARAM_OK;
    double value = 0.0;

    if (!intact(node, frame, STEWART_PARAM_REQUEST_1_LENGTH, false)) {
        return;
    }
    stewart_param_request_1_unpack(&request, frame->data, STEWART_PARAM_REQUEST_1_LENGTH);
    if (!stewart_param_request_1_alive_is_in_range(request.alive)
        || !stewart_param_request_1_write_is_in_range(request.write)
        || !stewart_param_request_1_value_is_in_range(request.value)) {
        refuse(node, OUT_OF_RANGE, false);
        return;
    }
    if (!fresh(node, LINK_RX_PARAM, request.alive, LINK_COUNT_RX_PARAM_REQUEST, false)) {
        return;
    }
    param = link_param_find(request.param);
    if (param == NULL) {
        result = PARAM_UNKNOWN;
    } else {
        if (request.write != 0u) {
            if (node->sm.state != LINK_DISABLED && node->sm.state != LINK_FAULT) {
                result = PARAM_WRONG_STATE;
            } else if (!link_param_write(&node->config, param, (double)request.value, &changed)) {
                result = PARAM_OUT_OF_RANGE;
            } else {
                node->config = changed;
                link_configure(node);
            }
        }
        value = link_param_read(&node->config, param);
    }
    send_param_reply(node, request.param, request.write, result, value);
}

static void on_host_heartbeat(struct link_node *node, const struct link_frame *frame)
{
    struct stewart_host_heartbeat_t beat;

    if (!intact(node, frame, STEWART_HOST_HEARTBEAT_LENGTH, false)) {
        return;
    }
    stewart_host_heartbeat_unpack(&beat, frame->data, STEWART_HOST_HEARTBEAT_LENGTH);
    if (!stewart_host_heartbeat_alive_is_in_range(beat.alive)) {
        refuse(node, OUT_OF_RANGE, false);
        return;
    }
    if (!fresh(node, LINK_RX_HOST_HEARTBEAT, beat.alive, LINK_COUNT_RX_HOST_HEARTBEAT, false)) {
        return;
    }
    if (beat.version != LINK_PROTOCOL_VERSION) {
        node->counters[LINK_COUNT_HOST_VERSION_MISMATCH]++;
        return;
    }
    node->host_seen = true;
    node->host_tick = node->tick;
}

static bool protocol_id(uint32_t id)
{
    uint32_t i;

    if (id == STEWART_ESTOP_FRAME_ID || id == STEWART_SYNC_FRAME_ID || id == STEWART_HOST_HEARTBEAT_FRAME_ID) {
        return true;
    }
    for (i = 0u; i < sizeof(PER_NODE_BASES) / sizeof(PER_NODE_BASES[0]); i++) {
        if (id > PER_NODE_BASES[i] && id <= PER_NODE_BASES[i] + 6u) {
            return true;
        }
    }
    return false;
}

void link_foreign(struct link_node *node)
{
    node->diagnostic.foreign++;
}

void link_on_frame(struct link_node *node, const struct link_frame *frame, int64_t since_us)
{
    uint32_t id = frame->id;
    int64_t arrival_us = node->tick * node->dt_us + since_us; /* the node's local time */

    if ((frame->flags & LINK_FRAME_EXTENDED) != 0u || !protocol_id(id)) {
        link_foreign(node);
    } else if (id == STEWART_ESTOP_FRAME_ID) {
        on_estop(node, frame);
    } else if (id == STEWART_SYNC_FRAME_ID) {
        on_sync(node, frame, arrival_us);
    } else if (id == STEWART_HOST_HEARTBEAT_FRAME_ID) {
        on_host_heartbeat(node, frame);
    } else if (id == NODE_ID(STEWART_SETPOINT_1_FRAME_ID, node->node_id)) {
        on_setpoint(node, frame, arrival_us);
    } else if (id == NODE_ID(STEWART_COMMAND_1_FRAME_ID, node->node_id)) {
        on_command(node, frame);
    } else if (id == NODE_ID(STEWART_PARAM_REQUEST_1_FRAME_ID, node->node_id)) {
        on_param(node, frame);
    } /* another node's frame, or one the nodes send: not this node's business */
}
