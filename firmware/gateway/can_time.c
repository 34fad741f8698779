/*
 * can_time.c - the CAN timer extended past its wrap (can_time.h).
 */
#include "can_time.h"

uint32_t can_time_compose(uint16_t wraps, uint16_t cantim, bool overflow_pending)
{
    if (overflow_pending && cantim < CAN_TIME_HALF_WRAP) {
        wraps++;                        /* rolled over; OVRIT has not run yet */
    }
    return ((uint32_t)wraps << 16) | cantim;
}

uint32_t can_time_extend(uint32_t now, uint16_t stamp)
{
    return now - (uint16_t)((uint16_t)now - stamp);
}
