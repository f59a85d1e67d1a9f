/*
 * `make -C firmware qemu-check`: the core, built for a Cortex-M4F as for the target, plays the
 * differential test's vectors (check.h) on an emulated MPS2-AN386 (QEMU) and compares every
 * frame it sends and every drive command with the Python reference's, within the float32
 * build's tolerances (harness/differential.py FLOAT32_FRAMES, FLOAT32_DRIVE); exits 1 on any
 * mismatch. Under `-icount shift=0` QEMU runs one instruction per virtual nanosecond, so the
 * SysTick (25 MHz: 40 instructions a count) measures what each call of the core costs: the
 * check prints the marked worst-case millisecond's (a SYNC and a SETPOINT arriving, the step
 * with everything to do), and the dearest step and the dearest frame of all the streams.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "hal.h"
#include "node.h"
#include "stewart.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define INSTRUCTIONS_PER_TICK 40u /* 1 ns per instruction (-icount shift=0), SysTick at 25 MHz */
#define MAX_SENT 32u

void initialise_monitor_handles(void);

static struct link_node node;
static struct check_frame sent[MAX_SENT];
static uint32_t sent_count;
static int32_t encoder_counts;
static bool encoder_ok = true;
static float drive;
static bool holding;

void hal_can_send(const struct link_node *from, uint16_t id, const uint8_t *data, uint8_t len)
{
    (void)from;
    if (sent_count < MAX_SENT) {
        sent[sent_count].id = id;
        sent[sent_count].len = len;
        memcpy(sent[sent_count].data, data, len);
    }
    sent_count++;
}

int32_t hal_encoder_read(const struct link_node *from)
{
    (void)from;
    return encoder_counts;
}

bool hal_encoder_ok(const struct link_node *from)
{
    (void)from;
    return encoder_ok;
}

void hal_actuator_drive(const struct link_node *from, real u)
{
    (void)from;
    drive = u;
    holding = false;
}

void hal_actuator_hold(const struct link_node *from)
{
    (void)from;
    drive = 0.0f;
    holding = true;
}

void hal_note_state(const struct link_node *from, uint8_t old, uint8_t state)
{
    (void)from;
    (void)old;
    (void)state;
}

void hal_note_fault(const struct link_node *from, uint16_t fresh)
{
    (void)from;
    (void)fresh;
}

static bool near(int32_t a, int32_t b, int32_t most)
{
    return a - b <= most && b - a <= most;
}

/* the reference's frame and the node's agree: the same bytes, or for STATUS and EMCY the same
 * signals but the scaled measurements, each within its tolerance in counts */
static bool same_frame(const struct check_frame *expected, const struct check_frame *got)
{
    uint32_t base = expected->id & ~0x7u;

    if (expected->id != got->id || expected->len != got->len) {
        return false;
    }
    if (memcmp(expected->data, got->data, expected->len) == 0) {
        return true;
    }
    if (base == (STEWART_STATUS_1_FRAME_ID & ~0x7u)) {
        struct stewart_status_1_t a, b;
        stewart_status_1_unpack(&a, expected->data, expected->len);
        stewart_status_1_unpack(&b, got->data, got->len);
        return a.alive == b.alive && a.state == b.state && a.fault == b.fault
               && near(a.position, b.position, CHECK_STATUS_POSITION_COUNTS)
               && near(a.velocity, b.velocity, CHECK_STATUS_VELOCITY_COUNTS)
               && near(a.following_error, b.following_error, CHECK_STATUS_FOLLOWING_ERROR_COUNTS);
    }
    if (base == (STEWART_EMCY_1_FRAME_ID & ~0x7u)) {
        struct stewart_emcy_1_t a, b;
        stewart_emcy_1_unpack(&a, expected->data, expected->len);
        stewart_emcy_1_unpack(&b, got->data, got->len);
        return a.alive == b.alive && a.state == b.state && a.fault == b.fault && a.faults == b.faults
               && near(a.position, b.position, CHECK_EMCY_POSITION_COUNTS);
    }
    return false;
}

/* one event on the node; the SysTick counts it took */
static uint32_t play(const struct check_event *event)
{
    struct link_frame frame;
    uint32_t start = SYST_CVR;

    switch (event->kind) {
    case CHECK_FRAME:
        frame.id = event->id;
        frame.flags = event->flags;
        frame.dlc = event->dlc;
        memcpy(frame.data, event->data, sizeof(frame.data));
        start = SYST_CVR;
        link_on_frame(&node, &frame, event->since_us);
        break;
    case CHECK_STEP:
        encoder_counts = event->counts;
        encoder_ok = (event->step_flags & CHECK_ENCODER_OK) != 0u;
        start = SYST_CVR;
        link_step(&node);
        break;
    case CHECK_STALL:
        link_stall(&node);
        break;
    default:
        link_internal_error(&node);
        break;
    }
    return (start - SYST_CVR) & 0xFFFFFFu;
}

/* the event's outputs against the reference's: 0 or 1 mismatch (printed) */
static int compare(const struct check_stream *stream, int32_t index)
{
    const struct check_event *event = &stream->events[index];
    uint32_t i;

    if (sent_count != event->count) {
        printf("%s: event %ld: %lu frames sent, the reference %u\n", stream->name, (long)index,
               (unsigned long)sent_count, event->count);
        return 1;
    }
    for (i = 0u; i < sent_count; i++) {
        if (!same_frame(&stream->outputs[event->first + i], &sent[i])) {
            printf("%s: event %ld: frame 0x%03X differs\n", stream->name, (long)index, sent[i].id);
            return 1;
        }
    }
    if (event->kind == CHECK_STEP) {
        bool hold = (event->step_flags & CHECK_HOLD) != 0u;
        if (hold != holding || (!hold && !(fabsf(drive - event->drive) <= CHECK_DRIVE_TOLERANCE))) {
            printf("%s: event %ld: drive %g, the reference %g\n", stream->name, (long)index, (double)drive,
                   (double)event->drive);
            return 1;
        }
    }
    return 0;
}

int main(void)
{
    uint32_t dearest_step = 0u, dearest_frame = 0u, dearest_id = 0u, worst_case = 0u, events = 0u;
    int mismatches = 0;
    int32_t s, i;

    initialise_monitor_handles();
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* the processor clock, no interrupt, on */
    for (s = 0; s < CHECK_STREAM_COUNT; s++) {
        const struct check_stream *stream = &CHECK_STREAMS[s];
        int failed = 0;

        encoder_counts = 0;
        encoder_ok = true;
        if (link_init(&node, stream->node_id, &stream->config) != LINK_CONFIG_OK) {
            printf("%s: the core refuses the configuration\n", stream->name);
            mismatches++;
            continue;
        }
        for (i = 0; i < stream->count && !failed; i++) {
            const struct check_event *event = &stream->events[i];
            uint32_t ticks;

            sent_count = 0u;
            ticks = play(event);
            worst_case += event->measured ? ticks : 0u;
            if (event->kind == CHECK_STEP && ticks > dearest_step) {
                dearest_step = ticks;
            } else if (event->kind == CHECK_FRAME && ticks > dearest_frame) {
                dearest_frame = ticks;
                dearest_id = event->id;
            }
            failed = compare(stream, i);
            events++;
        }
        mismatches += failed;
    }
    printf("qemu-check: %lu events of %ld streams, %d mismatching\n", (unsigned long)events,
           (long)CHECK_STREAM_COUNT, mismatches);
    printf("qemu-check: instructions (+-%u each): worst-case millisecond %lu, dearest step %lu, dearest frame %lu"
           " (0x%03lX)\n",
           INSTRUCTIONS_PER_TICK, (unsigned long)(worst_case * INSTRUCTIONS_PER_TICK),
           (unsigned long)(dearest_step * INSTRUCTIONS_PER_TICK), (unsigned long)(dearest_frame * INSTRUCTIONS_PER_TICK),
           (unsigned long)dearest_id);
    return mismatches == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
