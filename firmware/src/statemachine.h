/*
 * The node state machine, exactly protocol/SPEC.md's (firmware_sim/statemachine.py), and
 * nothing else: it holds no physics; the node calls the events and acts on every change
 * through `on_change`.
 */
#ifndef LINK_STATEMACHINE_H
#define LINK_STATEMACHINE_H

#include <stdbool.h>
#include <stdint.h>

/* protocol.NodeState, Command, AckResult and Fault (protocol/enums.py) */
enum link_state { LINK_BOOT, LINK_DISABLED, LINK_HOMING, LINK_ENABLED, LINK_STOPPING, LINK_FAULT };
enum link_command { LINK_ENABLE = 1, LINK_DISABLE, LINK_HOME, LINK_CLEAR_FAULT, LINK_QUICK_STOP, LINK_REBOOT };
enum link_ack { LINK_ACCEPTED, LINK_WRONG_STATE, LINK_CAUSE_ACTIVE, LINK_UNKNOWN_COMMAND };

#define LINK_FAULT_FOLLOWING_ERROR 0x0001u
#define LINK_FAULT_STROKE_LIMIT 0x0002u
#define LINK_FAULT_VELOCITY_LIMIT 0x0004u
#define LINK_FAULT_HOST_HEARTBEAT_TIMEOUT 0x0008u
#define LINK_FAULT_SETPOINT_TIMEOUT 0x0010u
#define LINK_FAULT_ENCODER 0x0020u
#define LINK_FAULT_ESTOP 0x0040u
#define LINK_FAULT_E2E_ERRORS 0x0080u
#define LINK_FAULT_INTERNAL 0x8000u

struct link_sm {
    uint8_t state;        /* enum link_state */
    uint16_t faults;      /* latched fault bits */
    uint8_t stop_target;  /* DISABLED or FAULT while STOPPING */
    uint16_t blocking;    /* the causes that blocked the last command (CAUSE_ACTIVE) */
    void (*on_change)(void *context, uint8_t old_state, uint8_t new_state);
    void *context;
};

/** BOOT, no fault; on_change(context, old, new) on every change. */
void link_sm_init(struct link_sm *sm, void (*on_change)(void *, uint8_t, uint8_t), void *context);

/** True while the leg follows a path (ENABLED, HOMING). */
static inline bool link_moving(uint8_t state)
{
    return state == LINK_ENABLED || state == LINK_HOMING;
}

/** Apply a host command (any value); `blocking` = the fault causes active now. */
enum link_ack link_sm_command(struct link_sm *sm, uint8_t command, uint16_t blocking);

void link_sm_boot_done(struct link_sm *sm);    /* BOOT -> DISABLED */
void link_sm_homing_done(struct link_sm *sm);  /* HOMING -> ENABLED */
void link_sm_stopped(struct link_sm *sm);      /* STOPPING -> DISABLED or FAULT */

/** A protection tripped (only while moving): latch `bits`, stop to FAULT; the new bits. */
uint16_t link_sm_trip(struct link_sm *sm, uint16_t bits);

/** ESTOP (any state); the new bits. */
uint16_t link_sm_estop(struct link_sm *sm);

/** A firmware error (any state): INTERNAL; the new bits. */
uint16_t link_sm_internal_error(struct link_sm *sm);

/** Power cycle: BOOT, faults cleared (on_change is told even from BOOT). */
void link_sm_reboot(struct link_sm *sm);

#endif
