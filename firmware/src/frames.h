/*
 * The frames a node sends (firmware_sim/logic.py's send_*): packed by the cantools-generated
 * protocol/c/stewart.c (every node's frame of a kind has one layout: the node-1 functions
 * pack them all, at the node's own id), scaled here with halves rounded to even as the Python
 * codec does, protected by protocol/c/stewart_e2e.c. The frame handler, link_on_frame(), is
 * here too.
 */
#ifndef LINK_FRAMES_H
#define LINK_FRAMES_H

#include <stdint.h>

#include "node.h"

void link_send_status(struct link_node *node);
void link_send_heartbeat(struct link_node *node);
void link_send_diagnostic(struct link_node *node);
void link_send_emcy(struct link_node *node, uint16_t fresh);

/** STATUS.Fault of a fault word: 0 none, else 1 + the lowest set bit (bit 15: 15). */
uint8_t link_fault_code(uint16_t faults);

#endif
