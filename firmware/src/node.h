/*
 * One link node: the firmware of a leg's microcontroller (firmware_sim/logic.py, in C). A port
 * keeps one struct link_node (no heap: every buffer has a fixed size), hands it its
 * configuration at start and then, from its interrupts or main loop:
 *
 *     link_init(&node, id, &config);              // BOOT; refuses a config that breaks a rule
 *     link_on_frame(&node, &frame, since_us);    // each received frame, us after the last step
 *     link_step(&node);                           // once per control period (1 kHz)
 *
 * The node reads the encoder, drives the actuator and sends frames through hal.h. Times are
 * whole microseconds (int64_t); positions m, velocities m/s, accelerations m/s^2 (real).
 */
#ifndef LINK_NODE_H
#define LINK_NODE_H

#include <stdbool.h>
#include <stdint.h>

#include "clock.h"
#include "config.h"
#include "control.h"
#include "link_config.h"
#include "real.h"
#include "setpoints.h"
#include "statemachine.h"
#include "stewart_e2e.h"

/** A received classic CAN frame (flags: any of LINK_FRAME_*). */
struct link_frame {
    uint32_t id;
    uint8_t flags;
    uint8_t dlc;
    uint8_t data[8];
};

#define LINK_FRAME_EXTENDED 0x01u
#define LINK_FRAME_REMOTE 0x02u
#define LINK_FRAME_ERROR 0x04u
#define LINK_FRAME_FD 0x08u

/** The frame kinds a node receives, and sends, with an alive counter each. */
enum link_rx { LINK_RX_SYNC, LINK_RX_SETPOINT, LINK_RX_COMMAND, LINK_RX_PARAM, LINK_RX_HOST_HEARTBEAT, LINK_RXS };
enum link_tx { LINK_TX_STATUS, LINK_TX_EMCY, LINK_TX_ACK, LINK_TX_PARAM, LINK_TX_HEARTBEAT, LINK_TXS };

/** The last `size` ticks at which something happened, oldest first (a ring). */
struct link_ticks {
    int64_t at[LINK_REFUSED_SLOTS];
    uint16_t head;
    uint16_t count;
    uint16_t size;
};

/** What DIAGNOSTIC reports over its period (then counted afresh). */
struct link_diagnostic {
    uint32_t bad_crc, bad_counter, implausible, malformed, foreign;
    int64_t sync_gap_ms;   /* the longest gap between two SYNCs */
    bool lead_min_known;
    int64_t lead_min_us;   /* the buffer's least reach (ENABLED only) */
};

struct link_node {
    uint8_t node_id;
    struct link_config boot_config; /* as handed to link_init: a reset restores it */
    struct link_config config;      /* with the parameters written since */

    /* constants derived from config (link_configure) */
    double dt;                      /* s, the control period */
    int64_t dt_us;
    real rdt;                       /* dt as real */
    real resolution;                /* m per encoder count */
    int64_t boot_ticks, heartbeat_ticks, diagnostic_ticks, diagnostic_delay_ticks;
    int64_t host_timeout_ticks, setpoint_timeout_ticks, settle_ticks, settle_max_ticks;
    int64_t window_ticks, sync_steps;
    int32_t e2e_limit;
    real fe_limit, v_limit, soft_min, soft_max, hard_min, hard_max, jump, decel, homing_speed;

    /* state */
    struct link_sm sm;
    struct link_clock clock;
    struct link_buffer buffer;
    struct link_loop loop;
    int64_t tick;                   /* control steps since power-on: the node's own clock */
    real measured, setpoint, setpoint_velocity, setpoint_acceleration;
    int64_t enabled_tick;
    bool stream_started, host_seen, sync_seen, periodic;
    int64_t stream_tick, host_tick, sync_tick, next_heartbeat, next_diagnostic;
    struct link_ticks refused;      /* refused frames on the node's setpoint id */
    struct link_ticks valid;        /* setpoints that passed every check */
    struct link_diagnostic diagnostic;
    bool stop_controlled;
    int64_t settle_left;
    struct stewart_e2e_rx rx[LINK_RXS];
    uint8_t tx_alive[LINK_TXS];
    uint32_t counters[LINK_COUNTERS];
};

/** Power-on: BOOT with `config` (copied), the leg where the encoder reads it. Returns
 * LINK_CONFIG_OK, or the index in LINK_FIELDS of the field that breaks a rule (the node is then
 * not started). */
int link_init(struct link_node *node, uint8_t node_id, const struct link_config *config);

/** One received frame, since_us after the last step began (any id: the node keeps its own,
 * the broadcast ones and counts foreign ones). */
void link_on_frame(struct link_node *node, const struct link_frame *frame, int64_t since_us);

/** A frame on an identifier the protocol does not use went by. */
void link_foreign(struct link_node *node);

/** One control period: read, control or hold, protect, heartbeat. */
void link_step(struct link_node *node);

/** A control period the MCU lost (hung): its clock runs on, nothing else. */
void link_stall(struct link_node *node);

/** A firmware error: INTERNAL latched, the leg stopped (any state). */
void link_internal_error(struct link_node *node);

/** How many of the coming steps may run late without changing anything the node does (the
 * leg held, no frame due). */
int64_t link_deferrable_steps(const struct link_node *node);

/** The node's bus time now (us; meaningful once node->clock.known). */
int64_t link_bus_time(const struct link_node *node);

/* for the frame handler and the protections (frames.c, protect.c) */
void link_trip(struct link_node *node, uint16_t bits);
void link_emcy(struct link_node *node, uint16_t fresh);
void link_configure(struct link_node *node);

#endif
