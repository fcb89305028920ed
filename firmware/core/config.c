/*
 * config.c - configuration record: defaults, CRC, load/store, range checks.
 */
#include "config.h"

#include <stddef.h>

#include "crc.h"
#include "hal.h"

static int slot_of(uint8_t param)
{
    const cfg_param_desc_t *d = cfg_param_find(param);
    return d ? (int)(d - cfg_params) : -1;
}

/* enum and bool parameters take whole numbers only */
/* the schema's integer = true: enums, flags, ms and Hz (the core uses them as integers) */
static bool whole_ok(const cfg_param_desc_t *d, float v)
{
    return !d->integer || v == (float)(int32_t)v;
}

bool config_is_mech(uint8_t param)
{
    const cfg_param_desc_t *d = cfg_param_find(param);
    return d != NULL && !d->global;
}

uint32_t config_crc(const config_t *c)
{
    return crc32_ieee(0u, (const uint8_t *)c, offsetof(config_t, crc));
}

static void stamp(config_t *c)
{
    c->magic = CONFIG_MAGIC;
    c->version = CONFIG_VERSION;
    c->size = (uint16_t)sizeof(config_t);
    c->schema_hash = MANDUCA_SCHEMA_HASH;
    c->crc = config_crc(c);
}

void config_defaults(config_t *c)
{
    for (size_t i = 0; i < sizeof(*c); i++) {
        ((uint8_t *)c)[i] = 0u;
    }
    for (int m = 0; m < MANDUCA_MAX_MECHANISMS; m++) {
        for (int s = 0; s < CFG_PARAM_COUNT; s++) {
            c->value[m][s] = cfg_params[s].def;
        }
    }
    stamp(c);
}

static bool in_range(const cfg_param_desc_t *d, float v)
{
    return v == v && v >= d->min && v <= d->max; /* v == v rejects NaN */
}

static bool values_valid(const config_t *c)
{
    for (int m = 0; m < MANDUCA_MAX_MECHANISMS; m++) {
        for (int s = 0; s < CFG_PARAM_COUNT; s++) {
            float v = c->value[m][s];
            if (!in_range(&cfg_params[s], v)) {
                return false;
            }
            if (!whole_ok(&cfg_params[s], v)) {
                return false;
            }
        }
    }
    return true;
}

bool config_load(config_t *c)
{
    if (hal_config_load(c, sizeof(*c)) && c->magic == CONFIG_MAGIC && c->version == CONFIG_VERSION &&
        c->size == sizeof(*c) && c->schema_hash == MANDUCA_SCHEMA_HASH && c->crc == config_crc(c) &&
        values_valid(c)) {
        return true;
    }
    config_defaults(c);
    return false;
}

bool config_save(config_t *c)
{
    stamp(c);
    return hal_config_store(c, sizeof(*c));
}

uint8_t config_check(uint8_t param, uint8_t mech, float value, uint8_t mechs, uint8_t *field)
{
    const cfg_param_desc_t *d = cfg_param_find(param);
    if (d == NULL) {
        *field = 0;
        return ERR_UNKNOWN_PARAM;
    }
    bool mech_ok = d->global ? mech == 0u : (mech >= 1u && mech <= mechs);
    if (!mech_ok) {
        *field = 1;
        return ERR_OUT_OF_RANGE;
    }
    if (!in_range(d, value) || !whole_ok(d, value)) {
        *field = 2;
        return ERR_OUT_OF_RANGE;
    }
    return 0;
}

float config_get(const config_t *c, uint8_t param, uint8_t m)
{
    int s = slot_of(param);
    if (s < 0) {
        return 0.0f;
    }
    if (cfg_params[s].global || m >= MANDUCA_MAX_MECHANISMS) {
        m = 0;
    }
    return c->value[m][s];
}

void config_set(config_t *c, uint8_t param, uint8_t m, float value)
{
    int s = slot_of(param);
    if (s < 0) {
        return;
    }
    if (cfg_params[s].global || m >= MANDUCA_MAX_MECHANISMS) {
        m = 0;
    }
    c->value[m][s] = value;
    c->crc = config_crc(c);
}
