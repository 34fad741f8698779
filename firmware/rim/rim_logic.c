/*
 * rim_logic.c - the rim's receive decision (see rim_logic.h).
 */
#include "aes.h"
#include "rim_logic.h"

#define U8_SATURATED    0xFFu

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
    r->rx.highest = r->ctr.committed;
    r->rx.ceiling = r->ctr.committed;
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
    bool trigger = v == RV_OK && !poll && radio_trigger_decode(rx.payload, rx.f.payload_len, trig);
    uint8_t disarm_mask = 0;
    bool disarm = v == RV_OK && !poll && !trigger
                  && radio_disarm_decode(rx.payload, rx.f.payload_len, &disarm_mask);
    bool sync = v == RV_OK && !trigger && rx.f.dst == F154_BROADCAST_ADDR
                && rx.f.payload_len == RADIO_SYNC_BYTES && rx.payload[0] == RADIO_PT_SYNC;
    if (v == RV_OK && !poll && !trigger && !disarm && !sync) {
        v = RV_BAD_PAYLOAD;     /* authentic, so its counter stays consumed */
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
    if (!trigger) {
        if (disarm && (disarm_mask & (1u << r->wheel))) {
            return RIM_DISARM;
        }
        return RIM_NONE;        /* a sync: its counter is the message */
    }
    return (trig->wheel_mask & (1u << r->wheel)) ? RIM_FIRE : RIM_NONE;
}

void rim_logic_poll(struct rim_logic *r)
{
    uint32_t live = r->rx.wanted > r->rx.highest ? r->rx.wanted : r->rx.highest;
    (void)ectr_poll(&r->ctr);
    (void)ectr_keep_ahead(&r->ctr, live, RIM_RX_LOW_WATER, RIM_RX_BLOCK);
    r->rx.ceiling = r->ctr.committed;   /* only what is persisted */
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
