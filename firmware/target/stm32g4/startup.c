/*
 * Start-up of the link node on an STM32G474 (Cortex-M4F): the vector table (the two
 * interrupts the node uses: FDCAN1 line 0 and TIM6), .data copied and .bss zeroed, the FPU on
 * (CPACR), then main(). Register level: no vendor code.
 */
#include <stdint.h>

#include "../cortex_m4f.h"

int main(void);
void reset_handler(void);
void fdcan1_it0_handler(void);
void tim6_handler(void);

#define FDCAN1_IT0_IRQ 21
#define TIM6_DAC_IRQ 54

/* a fault or an interrupt nobody expects: stop here; the independent watchdog resets the MCU
 * (the leg's valve closes with the enable line, which the reset releases) */
static void halt(void)
{
    for (;;) {
    }
}

__attribute__((section(".isr_vector"), used)) static void (*const vectors[16 + TIM6_DAC_IRQ + 1])(void) = {
    [0] = (void (*)(void))(&_estack),
    [1] = reset_handler,
    [2 ... 16 + FDCAN1_IT0_IRQ - 1] = halt,
    [16 + FDCAN1_IT0_IRQ] = fdcan1_it0_handler,
    [16 + FDCAN1_IT0_IRQ + 1 ... 16 + TIM6_DAC_IRQ - 1] = halt,
    [16 + TIM6_DAC_IRQ] = tim6_handler,
};

void reset_handler(void)
{
    cortex_m4f_start();
    main();
    halt();
}
