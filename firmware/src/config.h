/*
 * The node's configuration rules and its parameters over CAN (firmware_sim/config.py): every
 * field's own rule, the write bounds (protocol/params.py WRITE_BOUNDS) and the cross-field
 * rules, all from the generated tables of link_config.h; checked in double, as the reference
 * checks them, so a write is accepted or refused exactly as firmware_sim does.
 */
#ifndef LINK_CONFIG_RULES_H
#define LINK_CONFIG_RULES_H

#include <stdbool.h>
#include <stdint.h>

#include "link_config.h"

#define LINK_CONFIG_OK (-1)

/** LINK_CONFIG_OK, or the index in LINK_FIELDS of the first field that breaks a rule (the
 * fields in order, each against its own rule and write bounds, then the cross-field rules). */
int link_config_check(const struct link_config *config);

/** The parameter of CAN number `number`, or NULL for one the node does not know. */
const struct link_param *link_param_find(uint8_t id);

/** A parameter's value now (SI units, a count as a number). */
double link_param_read(const struct link_config *config, const struct link_param *param);

/** Write `value` into a copy of `config` if the bounds and every rule allow it: true, and
 * *changed holds the new config; false (out of range) leaves *changed undefined. */
bool link_param_write(const struct link_config *config, const struct link_param *param, double value,
                     struct link_config *changed);

#endif
