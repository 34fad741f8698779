/*
 * rim_logic.c - the rim's receive decision (see rim_logic.h).
 */
#include "aes.h"
#include "rim_logic.h"

#define U8_SATURATED    0xFFu

enum mark_step {
    MARK_NONE = 0,      /* no mark this boot (all used, or the store is corrupt) */
    MARK_WRITE,         /* to be programmed when the EEPROM is free */
    MARK_WAIT,          /* programming */
    MARK_OPEN,          /* landed: the boot window is open */
    MARK_ERASE,         /* the reservation covers the window: erasing the marks */
    MARK_DONE,
};

static uint32_t add_sat(uint32_t a, uint32_t b)
{
    return a > ECTR_VALUE_MAX - b ? ECTR_VALUE_MAX : a + b;
}

void rim_logic_init(struct rim_logic *r, const struct vehicle_cfg *cfg, uint8_t wheel,
                    uint16_t ctr_area)
{
    r->wheel = wheel;
    r->rx.pan = vcfg_pan(cfg);
    r->rx.my_short = (uint16_t)(RADIO_RIM_SHORT_BASE + wheel);
    r->rx.accept_broadcast = true;
    r->rx.peer_short = RADIO_TX_SHORT_ADDR;
    radio_node_ext_addr(cfg->eui_base, RADIO_TX_NODE_ID, r->rx.peer_ext);
    aes128_set_key(cfg->key);

    r->load = ectr_load(&r->ctr, ctr_area);
    r->rx.counter_valid = r->load != ECTR_CORRUPT;
    r->boot_marks = 0;
    for (uint8_t i = 0; i < RIM_BOOT_MARKS; i++) {
        if (ee_port_read((uint16_t)(RIM_BOOT_MARK_EE_ADDR + i)) != RIM_BOOT_MARK_ERASED) {
            r->boot_marks++;
        }
    }
    r->window_top = 0;
    r->erase_index = 0;
    r->own_covered = true;
    r->mark_step = (r->rx.counter_valid && r->boot_marks < RIM_BOOT_MARKS) ? MARK_WRITE : MARK_NONE;
    /* Everything the epochs since the reservation accepted lies at or below
     * C + m x window. */
    r->rx.highest = add_sat(r->ctr.committed, (uint32_t)r->boot_marks * RIM_BOOT_WINDOW);
    r->rx.ceiling = r->rx.highest;
    r->rx.wanted = 0;
    for (uint8_t i = 0; i < RV_COUNT; i++) {
        r->rej[i] = 0;
    }
    r->last_reject = RV_OK;
    r->accepted = 0;
    rim_logic_poll(r);
}

enum rim_action rim_logic_frame(struct rim_logic *r, const uint8_t *psdu, uint8_t len,
                                bool crc_ok, struct radio_trigger *trig,
                                enum radio_verdict *verdict)
{
    struct radio_rx rx;
    enum radio_verdict v = radio_open(&r->rx, psdu, len, crc_ok, &rx);

    uint8_t polled_wheel = 0;
    /* A stale poll is answered too: its reply carries the floor that lets
     * the transmitter move its counter above it (after a rim reset). */
    bool poll = (v == RV_OK || v == RV_REPLAY) && rx.f.dst == r->rx.my_short
                && radio_poll_decode(&psdu[rx.f.payload_off], rx.f.payload_len, &polled_wheel)
                && polled_wheel == r->wheel;
    /* The trigger first: the valve edge waits for nothing else. */
    uint8_t disarm_mask = 0;
    bool disarm = false;
    if (v == RV_OK && !poll && !radio_trigger_decode(rx.payload, rx.f.payload_len, trig)) {
        disarm = radio_disarm_decode(rx.payload, rx.f.payload_len, &disarm_mask);
        if (!disarm) {
            v = RV_BAD_PAYLOAD; /* authentic, so its counter stays consumed */
        }
    }
    *verdict = v;
    if (v != RV_OK) {
        if (r->rej[v] != RIM_REJ_SATURATED) {
            r->rej[v]++;
        }
        if (v != RV_OVERHEARD) {
            r->last_reject = (uint8_t)v;
        }
        if (v == RV_REPLAY) {
            if (poll) {
                return RIM_POLLED_STALE;
            }
            /* Authentic (the MIC passed) but at or below the floor: the
             * caller tells the transmitter the floor (a rim that rebooted
             * lies ahead of it until then). */
            if (!radio_trigger_decode(&psdu[rx.f.payload_off], rx.f.payload_len, trig)) {
                trig->wheel_mask = 0;
            }
            return RIM_REJECTED_STALE;
        }
        return RIM_NONE;
    }
    r->accepted++;
    if (poll) {
        return RIM_POLLED;
    }
    if (disarm) {
        return (disarm_mask & (1u << r->wheel)) ? RIM_DISARM : RIM_NONE;
    }
    return (trig->wheel_mask & (1u << r->wheel)) ? RIM_FIRE : RIM_NONE;
}

static uint16_t mark_addr(uint8_t i)
{
    return (uint16_t)(RIM_BOOT_MARK_EE_ADDR + i);
}

void rim_logic_poll(struct rim_logic *r)
{
    if (r->mark_step == MARK_WRITE) {
        if (ee_port_busy()) {
            return;
        }
        /* the first erased byte (a torn one counts as used) */
        uint8_t i = 0;
        while (i < RIM_BOOT_MARKS && ee_port_read(mark_addr(i)) != RIM_BOOT_MARK_ERASED) {
            i++;
        }
        if (i == RIM_BOOT_MARKS) {
            r->mark_step = MARK_NONE;
        } else {
            ee_port_write(mark_addr(i), RIM_BOOT_MARK_SET);
            r->mark_step = MARK_WAIT;
            return;
        }
    }
    if (r->mark_step == MARK_WAIT) {
        if (ee_port_busy()) {
            return;
        }
        r->window_top = add_sat(r->rx.ceiling, RIM_BOOT_WINDOW);
        r->mark_step = MARK_OPEN;
    }
    uint32_t live = r->rx.wanted > r->rx.highest ? r->rx.wanted : r->rx.highest;
    if (r->mark_step != MARK_ERASE) {
        (void)ectr_poll(&r->ctr);
        (void)ectr_keep_ahead(&r->ctr, live, RIM_RX_LOW_WATER, RIM_RX_BLOCK);
    }
    /* only what is persisted: the reservation, or the window of this boot's mark */
    r->rx.ceiling = r->ctr.committed > r->window_top ? r->ctr.committed : r->window_top;
    if (r->mark_step == MARK_OPEN && r->ctr.committed >= r->window_top && !r->ctr.writing
        && r->own_covered) {
        r->mark_step = MARK_ERASE;      /* the reservation covers this epoch now */
        r->erase_index = 0;
    }
    if (r->mark_step == MARK_NONE && r->ctr.committed > r->rx.highest && r->boot_marks
        && !r->ctr.writing && r->own_covered) {
        r->mark_step = MARK_ERASE;      /* all marks were used: free them again */
        r->erase_index = 0;
    }
    if (r->mark_step == MARK_ERASE && !ee_port_busy()) {
        while (r->erase_index < RIM_BOOT_MARKS
               && ee_port_read(mark_addr(r->erase_index)) == RIM_BOOT_MARK_ERASED) {
            r->erase_index++;
        }
        if (r->erase_index == RIM_BOOT_MARKS) {
            r->mark_step = MARK_DONE;
        } else {
            ee_port_write(mark_addr(r->erase_index), RIM_BOOT_MARK_ERASED);
        }
    }
}

bool rim_logic_window_open(const struct rim_logic *r)
{
    return r->mark_step >= MARK_OPEN;
}

bool rim_logic_eeprom_idle(const struct rim_logic *r)
{
    return (r->mark_step == MARK_NONE || r->mark_step == MARK_OPEN || r->mark_step == MARK_DONE)
           && !r->ctr.writing;
}

static uint8_t sat8(uint16_t v)
{
    return v > U8_SATURATED ? U8_SATURATED : (uint8_t)v;
}

uint8_t rim_logic_rej_class(const struct rim_logic *r, uint8_t cls)
{
    const uint16_t *j = r->rej;
    switch (cls) {
    case RIM_REJ_CLASS_MIC:
        return sat8((uint16_t)(j[RV_BAD_MIC] + j[RV_AES_FAULT]));
    case RIM_REJ_CLASS_REPLAY:
        return sat8((uint16_t)(j[RV_REPLAY] + j[RV_NO_COUNTER] + j[RV_BEYOND_CEILING]));
    case RIM_REJ_CLASS_ADDR:
        return sat8((uint16_t)(j[RV_WRONG_PAN] + j[RV_WRONG_DST] + j[RV_UNKNOWN_SRC]));
    default:
        return sat8((uint16_t)(j[RV_OVERSIZED] + j[RV_TRUNCATED] + j[RV_BAD_FCS]
                               + j[RV_BAD_FORMAT] + j[RV_BAD_SEC_LEVEL] + j[RV_BAD_PAYLOAD]));
    }
}
