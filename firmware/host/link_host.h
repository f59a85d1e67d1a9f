/*
 * The link node core built as a shared library for the host (libstewart_link.so): what
 * firmware_sim's C engine (firmware_sim/cengine.py) calls through ctypes. A static pool of
 * nodes (no heap), each used by one slot number; the actuator models and the bus stay in
 * Python. The host HAL (link_host.c): a step takes the encoder readings Python passes in and
 * leaves the drive commands in the arrays it is given; between steps the node asks Python for
 * the encoder through two callbacks; every frame a node sends goes into the outbox, which each
 * call empties first and Python reads after it.
 */
#ifndef LINK_HOST_H
#define LINK_HOST_H

#include <stdint.h>

#include "link_config.h"
#include "real.h"

#define LINK_HOST_SLOTS 64
#define LINK_HOST_OUTBOX 256
#define LINK_HOST_STATE 0xFFFFu
#define LINK_HOST_FAULT 0xFFFEu

/** A frame a node sent: the slot of its node, its id, its data; or a note for the log (id
 * LINK_HOST_STATE: data[0] from, data[1] to; LINK_HOST_FAULT: data[0..1] the fresh bits,
 * data[2..7] the node's tick then, little-endian). */
struct link_host_frame {
    int32_t slot;
    uint16_t id;
    uint8_t len;
    uint8_t data[8];
};

/** What a test or the runtime reads of a node (SI units; times in us). */
struct link_host_view {
    int64_t tick;
    int64_t bus_time_us;
    int64_t lead_us;
    int64_t path_end_us;
    real measured;
    real setpoint;
    real setpoint_velocity;
    real setpoint_acceleration;
    real loop_velocity;
    uint8_t state;
    uint8_t clock_known;
    uint16_t faults;
    uint32_t counters[LINK_COUNTERS];
    struct link_config config;
};

/** Flags of a node in link_host_step: its encoder's signal is there / the MCU is hung. */
#define LINK_HOST_ENCODER_OK 0x01u
#define LINK_HOST_FROZEN 0x02u

uint32_t link_host_layout(void);        /* LINK_CONFIG_LAYOUT it was built with */
int32_t link_host_real_size(void);      /* sizeof(real): 8 (double) or 4 (float) */
const struct link_host_frame *link_host_outbox(void);
void link_host_callbacks(int32_t (*read)(int32_t slot), int32_t (*ok)(int32_t slot));

/* Each of these empties the outbox, runs, and returns how many frames are in it now (more
 * than LINK_HOST_OUTBOX: some were lost, an error). */

/** Start the node of `slot`: its id and configuration; *broken = LINK_CONFIG_OK or the field. */
int32_t link_host_init(int32_t slot, uint8_t node_id, const struct link_config *config, int32_t *broken);
/** One received frame, to each node of `slots` in turn. */
int32_t link_host_frame(const int32_t *slots, int32_t count, uint32_t id, uint8_t flags, uint8_t dlc,
                        const uint8_t *data, int64_t since_us);
/** One control period of each node of `slots`: readings[i] its encoder (counts), flags[i] its
 * LINK_HOST_* flags; drive[i] gets its command, hold[i] 1 if it holds the leg instead. */
int32_t link_host_step(const int32_t *slots, int32_t count, const int32_t *readings, const uint8_t *flags,
                       real *drive, uint8_t *hold);
/** `steps` control periods of each node of `slots`, none of which may drive its leg (the
 * deferrable steps of held legs): readings[i * steps + k] node i's encoder at step k, flags[i]
 * its LINK_HOST_* flags for them all; held[i] 1 if node i held its leg in every one. */
int32_t link_host_step_held(const int32_t *slots, int32_t count, const int32_t *readings, const uint8_t *flags,
                            int32_t steps, uint8_t *held);
int32_t link_host_foreign(int32_t slot);
int32_t link_host_internal_error(int32_t slot);
int32_t link_host_reboot(int32_t slot);

/** The steps every node of `slots` may run late, at most `most`. */
int64_t link_host_deferrable_steps(const int32_t *slots, int32_t count, int64_t most);
void link_host_view(int32_t slot, struct link_host_view *view);

#endif
