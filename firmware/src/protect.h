/*
 * The node's protections (firmware_sim/logic.py): the causes that block ENABLE and CLEAR_FAULT,
 * the checks on every driven step (following error, speed, stroke, encoder), and the
 * degraded setpoint stream (E2E_ERRORS), with the rings of ticks it counts in.
 */
#ifndef LINK_PROTECT_H
#define LINK_PROTECT_H

#include <stdbool.h>
#include <stdint.h>

#include "node.h"

/** An empty ring keeping the last `size` ticks (at most LINK_REFUSED_SLOTS). */
void link_ticks_init(struct link_ticks *ticks, uint16_t size);

/** Note `tick` (the oldest falls out of a full ring). */
void link_ticks_add(struct link_ticks *ticks, int64_t tick);

/** Forget the ticks at or before `oldest`. */
void link_ticks_expire(struct link_ticks *ticks, int64_t oldest);

/** The fault causes present now: no host heartbeat or no SYNC (no time base) within the
 * heartbeat timeout, the encoder lost, the leg beyond its stroke. Refused frames never are. */
uint16_t link_active_causes(const struct link_node *node);

/** The bits a driven step trips: following error, measured speed, stroke, encoder lost or
 * jumping from `last` to `measured` (m). */
uint16_t link_drive_faults(const struct link_node *node, real measured, real last);

/** More refused frames on the setpoint id than e2e_error_limit within the window while fewer
 * than half the setpoints expected in it (since the stream began) passed. */
bool link_stream_degraded(struct link_node *node);

#endif
