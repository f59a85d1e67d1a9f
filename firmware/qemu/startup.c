/*
 * Start-up of the check program on QEMU's MPS2-AN386 (Cortex-M4F): the vector table, .data
 * copied and .bss zeroed, the FPU on (CPACR), C library constructors, main's status passed to
 * exit() (newlib's rdimon semihosting hands it back to QEMU).
 */
#include <stdint.h>
#include <stdlib.h>

#include "../target/cortex_m4f.h"

int main(void);
void __libc_init_array(void);
void reset_handler(void);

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
    cortex_m4f_start();
    __libc_init_array();
    exit(main());
}
