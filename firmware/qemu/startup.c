/*
 * Start-up of the check program on QEMU's MPS2-AN386 (Cortex-M4F): the vector table, .data
 * copied and .bss zeroed, the FPU on (CPACR), C library constructors, main's status passed to
 * exit() (newlib's rdimon semihosting hands it back to QEMU).
 */
#include <stdint.h>
#include <stdlib.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void __libc_init_array(void);
void reset_handler(void);

#define CPACR (*(volatile uint32_t *)0xE000ED88u)

static void fault_handler(void)
{
    for (;;) {
    }
}

__attribute__((section(".isr_vector"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(&_estack), reset_handler, fault_handler, fault_handler, fault_handler, fault_handler,
    fault_handler,
};

/* newlib's __libc_init_array calls these; nothing to do */
void _init(void) {}
void _fini(void) {}

void reset_handler(void)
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
    __libc_init_array();
    exit(main());
}
