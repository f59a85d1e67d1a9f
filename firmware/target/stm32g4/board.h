/*
 * The board around the link node on an STM32G474 (hal_stm32g4.c): clocks, pins, FDCAN1 at
 * 1 Mbit/s, the encoder on TIM2, a microsecond clock on TIM5, the 1 kHz tick on TIM6, the
 * servo valve's command on DAC1 and its enable line, the independent watchdog.
 */
#ifndef BOARD_H
#define BOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "node.h"

/** Clocks (170 MHz from a 24 MHz crystal), pins, CAN, timers, DAC: everything but the tick. */
void board_init(void);

/** The node id of the board's jumpers (PB1..PB3: 0..5 -> 1..6). */
uint8_t board_node_id(void);

/** Start the 1 kHz tick, the CAN receive interrupt and the watchdog (about 10 ms). */
void board_start(void);

/** Microseconds, free running. */
uint32_t board_micros(void);

/** The next received frame, false when there is none. */
bool board_receive(struct link_frame *frame);

/** Move queued frames into the CAN controller while it has room. */
void board_flush(void);

/** The watchdog sees the control loop alive. */
void board_kick(void);

#endif
