/*
 * The STM32G474's registers the link node uses (RM0440), by address: RCC, FLASH, PWR, GPIO,
 * FDCAN1 and its message RAM, TIM2 (encoder), TIM5 (microseconds), TIM6 (1 kHz), DAC1, IWDG,
 * NVIC. Only what hal_stm32g4.c and main.c touch.
 */
#ifndef STM32G4_H
#define STM32G4_H

#include <stdint.h>

#define REG(address) (*(volatile uint32_t *)(address))

#define RCC 0x40021000u
#define RCC_CR REG(RCC + 0x00u)
#define RCC_CFGR REG(RCC + 0x08u)
#define RCC_PLLCFGR REG(RCC + 0x0Cu)
#define RCC_AHB2ENR REG(RCC + 0x4Cu)
#define RCC_APB1ENR1 REG(RCC + 0x58u)
#define RCC_CCIPR REG(RCC + 0x88u)
#define RCC_CSR REG(RCC + 0x94u)

#define FLASH_ACR REG(0x40022000u)
#define PWR_CR5 REG(0x40007080u)

#define GPIOA 0x48000000u
#define GPIOB 0x48000400u
#define GPIO_MODER(port) REG((port) + 0x00u)
#define GPIO_PUPDR(port) REG((port) + 0x0Cu)
#define GPIO_IDR(port) REG((port) + 0x10u)
#define GPIO_BSRR(port) REG((port) + 0x18u)
#define GPIO_AFRL(port) REG((port) + 0x20u)
#define GPIO_AFRH(port) REG((port) + 0x24u)

#define FDCAN1 0x40006400u
#define FDCAN_CCCR REG(FDCAN1 + 0x18u)
#define FDCAN_NBTP REG(FDCAN1 + 0x1Cu)
#define FDCAN_IR REG(FDCAN1 + 0x50u)
#define FDCAN_IE REG(FDCAN1 + 0x54u)
#define FDCAN_ILE REG(FDCAN1 + 0x5Cu)
#define FDCAN_RXGFC REG(FDCAN1 + 0x80u)
#define FDCAN_RXF0S REG(FDCAN1 + 0x90u)
#define FDCAN_RXF0A REG(FDCAN1 + 0x94u)
#define FDCAN_TXBC REG(FDCAN1 + 0xC0u)
#define FDCAN_TXFQS REG(FDCAN1 + 0xC4u)
#define FDCAN_TXBAR REG(FDCAN1 + 0xCCu)
/* FDCAN1's message RAM (fixed layout on the G4): RX FIFO 0 and the TX buffers, 18 words each */
#define SRAMCAN 0x4000A400u
#define SRAMCAN_RXF0(i) (SRAMCAN + 0x0B0u + 72u * (i))
#define SRAMCAN_TXB(i) (SRAMCAN + 0x278u + 72u * (i))

#define TIM2 0x40000000u
#define TIM5 0x40000C00u
#define TIM6 0x40001000u
#define TIM_CR1(t) REG((t) + 0x00u)
#define TIM_SMCR(t) REG((t) + 0x08u)
#define TIM_DIER(t) REG((t) + 0x0Cu)
#define TIM_SR(t) REG((t) + 0x10u)
#define TIM_EGR(t) REG((t) + 0x14u)
#define TIM_CCMR1(t) REG((t) + 0x18u)
#define TIM_CNT(t) REG((t) + 0x24u)
#define TIM_PSC(t) REG((t) + 0x28u)
#define TIM_ARR(t) REG((t) + 0x2Cu)

#define DAC1 0x50000800u
#define DAC_CR REG(DAC1 + 0x00u)
#define DAC_DHR12R1 REG(DAC1 + 0x08u)

#define IWDG_KR REG(0x40003000u)
#define IWDG_PR REG(0x40003004u)
#define IWDG_RLR REG(0x40003008u)

#define NVIC_ISER(n) REG(0xE000E100u + 4u * (n))
#define NVIC_IPR(irq) (*(volatile uint8_t *)(0xE000E400u + (irq)))

#endif
