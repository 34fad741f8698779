/*
 * can_time.c - the CAN timer extended past its wrap (can_time.h): the
 * inline arithmetic as functions, for the host tests.
 */
#include "can_time.h"

uint32_t can_time_compose(uint16_t wraps, uint16_t cantim, bool overflow_pending)
{
    return can_time_compose_inline(wraps, cantim, overflow_pending);
}

uint32_t can_time_extend(uint32_t now, uint16_t stamp)
{
    return can_time_extend_inline(now, stamp);
}
