/*
 * The node's idea of bus time (firmware_sim/clock.py): its own clock (the control steps it
 * has run) plus an offset learnt from SYNC. While the leg does not follow setpoints each SYNC
 * sets the clock (a new host is followed from its first SYNC); while it does, a SYNC, which can
 * only arrive after the time it carries, is a lower bound of the offset: the estimate follows
 * the largest, decaying by LINK_DRIFT_US per SYNC, and ignores one LINK_RESYNC_US away. Times
 * are whole microseconds: exact however long the node runs.
 */
#ifndef LINK_CLOCK_H
#define LINK_CLOCK_H

#include <stdbool.h>
#include <stdint.h>

#define LINK_DRIFT_US 1          /* the estimate's decay per SYNC (tracks 200 ppm) */
#define LINK_RESYNC_US 500000    /* while following setpoints, a SYNC this far off is ignored */
#define LINK_WRAP_US 4096000     /* the wire's time wraps after 4096 ms */

struct link_clock {
    int64_t offset_us;  /* bus time = local time + offset, once known */
    bool known;         /* false until the first SYNC */
};

void link_clock_init(struct link_clock *clock);

/** The bus time (us) whose wire value (ms modulo 4096) is wire_ms, nearest near_us. */
int64_t link_unwrap(uint16_t wire_ms, int64_t near_us);

/** Bus time (us) at local time local_us (the offset is 0 until known). */
static inline int64_t link_clock_now(const struct link_clock *clock, int64_t local_us)
{
    return local_us + clock->offset_us;
}

/** Take one SYNC (its wire time, its local arrival, us): it sets the clock, or with
 * `following` (the leg follows setpoints) only disciplines it. Returns its full bus time (us). */
int64_t link_clock_sync(struct link_clock *clock, uint16_t wire_ms, int64_t arrival_us, bool following);

#endif
