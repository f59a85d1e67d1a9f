/*
 * What every Cortex-M4F start-up here does before main() (the STM32G4's and QEMU's): .data
 * copied from flash, .bss zeroed (the symbols of sections.ld), the FPU on (CPACR).
 */
#ifndef LINK_CORTEX_M4F_H
#define LINK_CORTEX_M4F_H

#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;

#define CPACR (*(volatile uint32_t *)0xE000ED88u)

static inline void cortex_m4f_start(void)
{
    uint32_t *from = &_sidata;
    uint32_t *to;

    for (to = &_sdata; to < &_edata;) {
        *to++ = *from++;
    }
    for (to = &_sbss; to < &_ebss;) {
        *to++ = 0u;
    }
    CPACR |= 0xFu << 20; /* CP10 and CP11: full access to the FPU */
    __asm volatile("dsb\n\tisb");
}

#endif
