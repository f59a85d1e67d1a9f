/*
 * The link node on an STM32G474: the board up, the node started with the packaged defaults
 * (LINK_CONFIG_DEFAULT, generated from firmware_sim/defaults.yaml) and the id of its jumpers,
 * then interrupts only: TIM6 runs the 1 kHz step, FDCAN1 hands each received frame to the
 * node with its arrival in microseconds after the step began. Both at one priority, so the
 * node is never entered twice; the step kicks the watchdog, so a hung MCU resets.
 */
#include "board.h"
#include "stm32g4.h"

static struct link_node node;
static uint32_t step_began; /* us, board_micros() at the last tick */

void tim6_handler(void)
{
    TIM_SR(TIM6) = 0u;
    step_began = board_micros();
    link_step(&node);
    board_flush();
    board_kick();
}

void fdcan1_it0_handler(void)
{
    struct link_frame frame;

    FDCAN_IR = 1u; /* RF0N */
    while (board_receive(&frame)) {
        link_on_frame(&node, &frame, (int64_t)(uint32_t)(board_micros() - step_began));
    }
}

int main(void)
{
    board_init();
    if (link_init(&node, board_node_id(), &LINK_CONFIG_DEFAULT) != LINK_CONFIG_OK) {
        return 1; /* a configuration that breaks a rule: never on the bus (startup halts) */
    }
    board_start();
    for (;;) {
        __asm volatile("wfi");
    }
}
