/*
 * The link node's HAL (firmware/src/hal.h) and its board on an STM32G474, register level
 * (RM0440): FDCAN1 (PA11 RX, PA12 TX) in classic CAN at 1 Mbit/s, every frame into RX FIFO 0
 * (the node filters and counts foreign ones itself), a 16-frame ring in front of the 3 TX
 * buffers; the leg's encoder in quadrature on TIM2 (PA0, PA1), its line-fault input on PB0
 * (low: signal lost); the servo valve's command on DAC1 (PA4, mid-scale = 0) and its enable
 * line on PA5 (low: valve closed, brake on). Never run on silicon: see docs/firmware.md.
 */
#include <string.h>

#include "board.h"
#include "hal.h"
#include "stm32g4.h"

#define TX_RING 16u

static struct {
    uint16_t id;
    uint8_t len;
    uint8_t data[8];
} tx_ring[TX_RING];
static uint32_t tx_head, tx_count;

static void wait_for(volatile uint32_t *reg, uint32_t mask, uint32_t value)
{
    while ((*reg & mask) != value) {
    }
}

static void clocks(void)
{
    RCC_CR |= 1u << 16; /* HSE on (24 MHz) */
    wait_for(&RCC_CR, 1u << 17, 1u << 17);
    RCC_APB1ENR1 |= 1u << 28;                               /* PWR */
    RCC_CFGR = (RCC_CFGR & ~(0xFu << 4)) | (0x8u << 4);     /* AHB /2 while entering boost mode */
    PWR_CR5 &= ~(1u << 8);                                   /* range 1 boost: up to 170 MHz */
    FLASH_ACR = 4u | (1u << 8) | (1u << 9) | (1u << 10);     /* 4 wait states, prefetch, caches */
    RCC_PLLCFGR = 3u | (5u << 4) | (85u << 8) | (1u << 24); /* HSE /6 x85 /2 = 170 MHz on R */
    RCC_CR |= 1u << 24;
    wait_for(&RCC_CR, 1u << 25, 1u << 25);
    RCC_CFGR = (RCC_CFGR & ~3u) | 3u; /* system clock: PLL */
    wait_for(&RCC_CFGR, 3u << 2, 3u << 2);
    RCC_CFGR &= ~(0xFu << 4); /* AHB /1 */
}

static void pins(void)
{
    RCC_AHB2ENR |= (1u << 0) | (1u << 1) | (1u << 16); /* GPIOA, GPIOB, DAC1 */
    /* PA0, PA1 AF1 (TIM2), PA4 analog, PA5 output, PA11, PA12 AF9 (FDCAN1) */
    GPIO_MODER(GPIOA) = (GPIO_MODER(GPIOA) & ~0x03C00F0Fu) | 0x0280070Au;
    GPIO_AFRL(GPIOA) = (GPIO_AFRL(GPIOA) & ~0xFFu) | 0x11u;
    GPIO_AFRH(GPIOA) = (GPIO_AFRH(GPIOA) & ~0x000FF000u) | 0x00099000u;
    /* PB0 (encoder line fault), PB1..PB3 (node id jumpers): inputs with pull-ups */
    GPIO_MODER(GPIOB) &= ~0xFFu;
    GPIO_PUPDR(GPIOB) = (GPIO_PUPDR(GPIOB) & ~0xFFu) | 0x55u;
}

static void can(void)
{
    RCC_APB1ENR1 |= 1u << 25;                                /* FDCAN */
    RCC_CCIPR = (RCC_CCIPR & ~(3u << 24)) | (2u << 24);      /* its clock: PCLK1, 170 MHz */
    FDCAN_CCCR |= 1u;                                        /* INIT */
    wait_for(&FDCAN_CCCR, 1u, 1u);
    FDCAN_CCCR |= 2u;                                        /* CCE: configuration allowed */
    FDCAN_NBTP = (2u << 25) | (9u << 16) | (12u << 8) | 2u;  /* /10, 1 + 13 + 3 tq: 1 Mbit/s, 82 % */
    FDCAN_RXGFC = 0u;                                        /* no filters: everything into FIFO 0 */
    FDCAN_TXBC = 0u;                                         /* TX FIFO mode */
    FDCAN_IE = 1u;                                           /* RF0NE: a new frame in FIFO 0 */
    FDCAN_ILE = 1u;                                          /* on interrupt line 0 */
}

static void timers(void)
{
    RCC_APB1ENR1 |= (1u << 0) | (1u << 3) | (1u << 4); /* TIM2, TIM5, TIM6 */
    TIM_CCMR1(TIM2) = 1u | (1u << 8);                   /* CC1, CC2 on TI1, TI2 */
    TIM_SMCR(TIM2) = 3u;                                /* encoder mode 3: both edges of both */
    TIM_CR1(TIM2) = 1u;
    TIM_PSC(TIM5) = 169u; /* 1 MHz */
    TIM_EGR(TIM5) = 1u;
    TIM_CR1(TIM5) = 1u;
    TIM_PSC(TIM6) = 169u; /* 1 MHz, an update every 1000: 1 kHz */
    TIM_ARR(TIM6) = 999u;
    TIM_EGR(TIM6) = 1u;
    TIM_SR(TIM6) = 0u;
    TIM_DIER(TIM6) = 1u;
}

void board_init(void)
{
    clocks();
    pins();
    can();
    timers();
    DAC_DHR12R1 = 2048u; /* mid-scale: no flow */
    DAC_CR = 1u;
}

uint8_t board_node_id(void)
{
    return (uint8_t)(1u + ((~GPIO_IDR(GPIOB) >> 1) & 0x7u) % 6u);
}

void board_start(void)
{
    NVIC_IPR(21) = 0x40u; /* FDCAN1 line 0 and TIM6 at one priority: never one inside the other */
    NVIC_IPR(54) = 0x40u;
    NVIC_ISER(0) = 1u << 21;
    NVIC_ISER(1) = 1u << (54 - 32);
    FDCAN_CCCR &= ~1u; /* leave INIT: on the bus */
    TIM_CR1(TIM6) = 1u;
    IWDG_KR = 0x5555u; /* unlock, LSI / 4 = 8 kHz, 80 counts: 10 ms */
    IWDG_PR = 0u;
    IWDG_RLR = 80u;
    IWDG_KR = 0xCCCCu;
}

uint32_t board_micros(void)
{
    return TIM_CNT(TIM5);
}

bool board_receive(struct link_frame *frame)
{
    uint32_t status = FDCAN_RXF0S;
    uint32_t index = (status >> 8) & 0x3u;
    volatile uint32_t *element = (volatile uint32_t *)SRAMCAN_RXF0(index);
    uint32_t header = element[0], info = element[1], low = element[2], high = element[3];

    if ((status & 0xFu) == 0u) {
        return false;
    }
    frame->flags = (uint8_t)(((header >> 30) & 1u ? LINK_FRAME_EXTENDED : 0u) | ((header >> 29) & 1u ? LINK_FRAME_REMOTE : 0u)
                             | ((info >> 21) & 1u ? LINK_FRAME_FD : 0u));
    frame->id = (frame->flags & LINK_FRAME_EXTENDED) != 0u ? header & 0x1FFFFFFFu : (header >> 18) & 0x7FFu;
    frame->dlc = (uint8_t)((info >> 16) & 0xFu);
    memcpy(frame->data, &low, 4u);
    memcpy(frame->data + 4, &high, 4u);
    FDCAN_RXF0A = index;
    return true;
}

void board_flush(void)
{
    while (tx_count > 0u && (FDCAN_TXFQS & (1u << 21)) == 0u) {
        uint32_t put = (FDCAN_TXFQS >> 16) & 0x3u;
        volatile uint32_t *element = (volatile uint32_t *)SRAMCAN_TXB(put);
        uint32_t words[2] = {0u, 0u};

        memcpy(words, tx_ring[tx_head].data, tx_ring[tx_head].len);
        element[0] = (uint32_t)tx_ring[tx_head].id << 18;
        element[1] = (uint32_t)tx_ring[tx_head].len << 16;
        element[2] = words[0];
        element[3] = words[1];
        FDCAN_TXBAR = 1u << put;
        tx_head = (tx_head + 1u) % TX_RING;
        tx_count--;
    }
}

void board_kick(void)
{
    IWDG_KR = 0xAAAAu;
}

void hal_can_send(const struct link_node *node, uint16_t id, const uint8_t *data, uint8_t len)
{
    uint32_t slot = (tx_head + tx_count) % TX_RING;

    (void)node;
    if (tx_count == TX_RING) { /* more than 16 frames within a millisecond: cannot happen at 1 Mbit/s */
        return;
    }
    tx_ring[slot].id = id;
    tx_ring[slot].len = len;
    memcpy(tx_ring[slot].data, data, len);
    tx_count++;
    board_flush();
}

int32_t hal_encoder_read(const struct link_node *node)
{
    (void)node;
    return (int32_t)TIM_CNT(TIM2);
}

bool hal_encoder_ok(const struct link_node *node)
{
    (void)node;
    return (GPIO_IDR(GPIOB) & 1u) != 0u;
}

void hal_actuator_drive(const struct link_node *node, real u)
{
    (void)node;
    DAC_DHR12R1 = (uint32_t)(2048.0f + u * 2047.0f);
    GPIO_BSRR(GPIOA) = 1u << 5; /* valve enabled */
}

void hal_actuator_hold(const struct link_node *node)
{
    (void)node;
    DAC_DHR12R1 = 2048u;
    GPIO_BSRR(GPIOA) = 1u << (5 + 16); /* valve closed, brake on */
}

/* this board keeps no log: the host has the node's STATUS, HEARTBEAT and EMCY */
void hal_note_state(const struct link_node *node, uint8_t from, uint8_t to)
{
    (void)node;
    (void)from;
    (void)to;
}

void hal_note_fault(const struct link_node *node, uint16_t fresh)
{
    (void)node;
    (void)fresh;
}
