/* The node's bus clock: see clock.h. */
#include "clock.h"

void link_clock_init(struct link_clock *clock)
{
    clock->offset_us = 0;
    clock->known = false;
}

/* a / b rounded down (b > 0), as Python's // */
static int64_t floor_div(int64_t a, int64_t b)
{
    int64_t q = a / b;
    return (a % b != 0 && a < 0) ? q - 1 : q;
}

int64_t link_unwrap(uint16_t wire_ms, int64_t near_us)
{
    int64_t base = (int64_t)wire_ms * 1000;
    return base + floor_div(near_us - base + LINK_WRAP_US / 2, LINK_WRAP_US) * LINK_WRAP_US;
}

int64_t link_clock_sync(struct link_clock *clock, uint16_t wire_ms, int64_t arrival_us, bool following)
{
    int64_t full, sample, gap;

    if (!clock->known) {
        full = (int64_t)wire_ms * 1000;
        clock->offset_us = full - arrival_us;
        clock->known = true;
        return full;
    }
    full = link_unwrap(wire_ms, arrival_us + clock->offset_us);
    sample = full - arrival_us;
    gap = sample - clock->offset_us;
    if (!following) {
        clock->offset_us = sample;
    } else if (gap <= LINK_RESYNC_US && gap >= -LINK_RESYNC_US) {
        clock->offset_us = (clock->offset_us - LINK_DRIFT_US > sample) ? clock->offset_us - LINK_DRIFT_US : sample;
    }
    return full;
}
