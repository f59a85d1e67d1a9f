/* The node state machine: see statemachine.h and protocol/SPEC.md's table. */
#include "statemachine.h"

#define BIT(state) (1u << (state))

/* the states in which each command is valid, by command value (0: none) */
static const uint8_t ALLOWED[LINK_REBOOT + 1] = {
    [LINK_ENABLE] = BIT(LINK_DISABLED),
    [LINK_DISABLE] = BIT(LINK_ENABLED) | BIT(LINK_HOMING),
    [LINK_HOME] = BIT(LINK_ENABLED),
    [LINK_CLEAR_FAULT] = BIT(LINK_FAULT),
    [LINK_QUICK_STOP] = BIT(LINK_DISABLED) | BIT(LINK_ENABLED) | BIT(LINK_HOMING) | BIT(LINK_STOPPING) | BIT(LINK_FAULT),
    [LINK_REBOOT] = BIT(LINK_BOOT) | BIT(LINK_DISABLED) | BIT(LINK_FAULT),
};

void link_sm_init(struct link_sm *sm, void (*on_change)(void *, uint8_t, uint8_t), void *context)
{
    sm->state = LINK_BOOT;
    sm->faults = 0u;
    sm->stop_target = LINK_DISABLED;
    sm->blocking = 0u;
    sm->on_change = on_change;
    sm->context = context;
}

static void go(struct link_sm *sm, uint8_t state)
{
    uint8_t old = sm->state;

    sm->state = state;
    if (old != state) {
        sm->on_change(sm->context, old, state);
    }
}

static enum link_ack blocked(struct link_sm *sm, uint16_t causes)
{
    sm->blocking = causes;
    return LINK_CAUSE_ACTIVE;
}

enum link_ack link_sm_command(struct link_sm *sm, uint8_t command, uint16_t blocking)
{
    sm->blocking = 0u;
    if (command < LINK_ENABLE || command > LINK_REBOOT) {
        return LINK_UNKNOWN_COMMAND;
    }
    if ((ALLOWED[command] & BIT(sm->state)) == 0u) {
        return LINK_WRONG_STATE;
    }
    switch (command) {
    case LINK_ENABLE:
        if (blocking != 0u) {
            return blocked(sm, blocking);
        }
        go(sm, LINK_ENABLED);
        break;
    case LINK_CLEAR_FAULT:
        if ((blocking & sm->faults) != 0u) {
            return blocked(sm, (uint16_t)(blocking & sm->faults));
        }
        sm->faults = 0u;
        go(sm, LINK_DISABLED);
        break;
    case LINK_HOME:
        go(sm, LINK_HOMING);
        break;
    case LINK_REBOOT:
        if ((sm->faults & LINK_FAULT_ESTOP) != 0u) {
            return blocked(sm, LINK_FAULT_ESTOP);
        }
        link_sm_reboot(sm);
        break;
    default: /* DISABLE or QUICK_STOP */
        if (sm->state == LINK_DISABLED || link_moving(sm->state)) {
            sm->stop_target = LINK_DISABLED;
            go(sm, LINK_STOPPING);
        }
        break;
    }
    return LINK_ACCEPTED;
}

void link_sm_boot_done(struct link_sm *sm)
{
    if (sm->state == LINK_BOOT) {
        go(sm, LINK_DISABLED);
    }
}

void link_sm_homing_done(struct link_sm *sm)
{
    if (sm->state == LINK_HOMING) {
        go(sm, LINK_ENABLED);
    }
}

void link_sm_stopped(struct link_sm *sm)
{
    if (sm->state == LINK_STOPPING) {
        go(sm, sm->stop_target);
    }
}

static uint16_t latch(struct link_sm *sm, uint16_t bits)
{
    uint16_t fresh = (uint16_t)(bits & ~sm->faults);

    sm->faults = (uint16_t)(sm->faults | bits);
    if (sm->state != LINK_FAULT) { /* in FAULT the leg is at rest already */
        sm->stop_target = LINK_FAULT;
        go(sm, LINK_STOPPING);
    }
    return fresh;
}

uint16_t link_sm_trip(struct link_sm *sm, uint16_t bits)
{
    return link_moving(sm->state) ? latch(sm, bits) : 0u;
}

uint16_t link_sm_estop(struct link_sm *sm)
{
    return latch(sm, LINK_FAULT_ESTOP);
}

uint16_t link_sm_internal_error(struct link_sm *sm)
{
    return latch(sm, LINK_FAULT_INTERNAL);
}

void link_sm_reboot(struct link_sm *sm)
{
    uint8_t old = sm->state;

    sm->faults = 0u;
    sm->stop_target = LINK_DISABLED;
    sm->state = LINK_BOOT;
    sm->on_change(sm->context, old, LINK_BOOT);
}
