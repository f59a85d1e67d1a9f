/*
 * What a port provides the link node: the hardware abstraction layer. The core (every other
 * file of firmware/src) touches no register; a port implements these functions for its
 * chip (firmware/target/stm32g4/hal_stm32g4.c) or its host (firmware/host/host_hal.c), and
 * its main loop calls link_step() once per control period and link_on_frame() for each
 * received frame (node.h). The node's parameters live in RAM: a reset restores the
 * configuration handed to link_init(), so there is nothing non-volatile to store.
 */
#ifndef LINK_HAL_H
#define LINK_HAL_H

#include <stdbool.h>
#include <stdint.h>

#include "real.h"

struct link_node;

/** Queue a classic CAN data frame (11-bit id, len <= 8 bytes) for transmission. */
void hal_can_send(const struct link_node *node, uint16_t id, const uint8_t *data, uint8_t len);

/** The leg's encoder now, in counts of encoder.resolution (m). */
int32_t hal_encoder_read(const struct link_node *node);

/** False while the encoder's signal is lost (line break, no index, ...). */
bool hal_encoder_ok(const struct link_node *node);

/** Drive the actuator with u in [-u_max, u_max] (normalised valve opening or speed demand). */
void hal_actuator_drive(const struct link_node *node, real u);

/** Hold the leg: valve closed, brake on. */
void hal_actuator_hold(const struct link_node *node);

/** The node changed state (enum link_state), and latched fault bits afresh: for a log, where
 * the port keeps one (else nothing to do). */
void hal_note_state(const struct link_node *node, uint8_t from, uint8_t to);
void hal_note_fault(const struct link_node *node, uint16_t fresh);

#endif
