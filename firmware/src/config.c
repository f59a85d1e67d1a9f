/* Configuration rules and parameters: see config.h. */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>

#include "config.h"

static const void *field_at(const struct link_config *config, uint8_t index)
{
    return (const char *)config + LINK_FIELDS[index].offset;
}

static double number(const struct link_config *config, uint8_t index)
{
    const struct link_field *field = &LINK_FIELDS[index];
    const void *where = field_at(config, index);

    if (field->kind == LINK_FIELD_REAL) {
        double value;
        memcpy(&value, where, sizeof(value));
        return value;
    }
    if (field->kind == LINK_FIELD_COUNT) {
        int32_t count;
        memcpy(&count, where, sizeof(count));
        return (double)count;
    }
    return (double)*(const uint8_t *)where;
}

static bool field_valid(const struct link_config *config, uint8_t index)
{
    const struct link_field *field = &LINK_FIELDS[index];
    double value = number(config, index);

    switch (field->kind) {
    case LINK_FIELD_CHOICE:
        return value < field->choices;
    case LINK_FIELD_COUNT:
        return value >= 1.0;
    default:
        if (!isfinite(value)) {
            return false;
        }
        return field->sign == LINK_SIGNED || (field->sign == LINK_NON_NEGATIVE ? value >= 0.0 : value > 0.0);
    }
}

static bool rule_holds(const struct link_config *config, const struct link_rule *rule)
{
    double left = rule->scale * number(config, rule->left);
    double right = rule->right == LINK_NO_FIELD ? rule->constant : number(config, rule->right);
    double steps;

    switch (rule->relation) {
    case LINK_LESS:
        return left < right;
    case LINK_LESS_EQUAL:
        return left <= right;
    default:
        steps = left / right;
        return fabs(steps - nearbyint(steps)) <= 1e-9 && nearbyint(steps) >= 1.0;
    }
}

static bool within_bounds(const struct link_config *config, uint8_t index)
{
    uint8_t i;

    for (i = 0u; i < LINK_PARAMS_COUNT; i++) {
        if (LINK_PARAMS[i].field == index) {
            double value = number(config, index);
            return LINK_PARAMS[i].low <= value && value <= LINK_PARAMS[i].high;
        }
    }
    return true; /* not a parameter: no write bounds */
}

int link_config_check(const struct link_config *config)
{
    uint8_t i;

    for (i = 0u; i < LINK_FIELDS_COUNT; i++) {
        if (!field_valid(config, i) || !within_bounds(config, i)) {
            return i;
        }
    }
    for (i = 0u; i < LINK_RULES_COUNT; i++) {
        if (!rule_holds(config, &LINK_RULES[i])) {
            return LINK_RULES[i].field;
        }
    }
    return LINK_CONFIG_OK;
}

const struct link_param *link_param_find(uint8_t id)
{
    uint8_t i;

    for (i = 0u; i < LINK_PARAMS_COUNT; i++) {
        if (LINK_PARAMS[i].number == id) {
            return &LINK_PARAMS[i];
        }
    }
    return NULL;
}

double link_param_read(const struct link_config *config, const struct link_param *param)
{
    return number(config, param->field);
}

bool link_param_write(const struct link_config *config, const struct link_param *param, double value,
                     struct link_config *changed)
{
    void *where;
    uint8_t i;

    if (!(param->low <= value && value <= param->high)) {
        return false;
    }
    *changed = *config;
    where = (char *)changed + LINK_FIELDS[param->field].offset;
    if (LINK_FIELDS[param->field].kind == LINK_FIELD_COUNT) {
        int32_t count = (int32_t)value;
        if ((double)count != value) {
            return false;
        }
        memcpy(where, &count, sizeof(count));
    } else {
        memcpy(where, &value, sizeof(value));
    }
    if (!field_valid(changed, param->field)) {
        return false;
    }
    for (i = 0u; i < LINK_RULES_COUNT; i++) {
        if (!rule_holds(changed, &LINK_RULES[i])) {
            return false;
        }
    }
    return true;
}
