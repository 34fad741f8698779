/*
 * radio_proto.h - the trigger chain's radio protocol between the
 * transmitter and the four rims (docs/radio_protocol.md is the prose).
 *
 * Every frame is the frame802154.h layout with security level 2 (MIC-64,
 * payload in clear), secured with AES-128 CCM* under the vehicle key. The
 * 13-byte nonce is the sender's extended address (most significant byte
 * first), the frame counter (most significant byte first) and the security
 * level, as in IEEE 802.15.4-2006 7.6.3.2 with the 2011 clarification of the
 * byte order.
 */
#ifndef RADIO_PROTO_H
#define RADIO_PROTO_H

#include <stdbool.h>
#include <stdint.h>

#include "ccm.h"
#include "frame802154.h"

#define RADIO_SEC_LEVEL         2u      /* MIC-64, no encryption */
#define RADIO_MIC_BYTES         8u
#define RADIO_EXT_ADDR_BYTES    8u

/* Short addresses; extended address = vehicle EUI base with byte 0 (the
 * least significant, first on air) replaced by the node id. */
#define RADIO_TX_SHORT_ADDR     0x0001u
#define RADIO_RIM_SHORT_BASE    0x0010u /* + wheel 0..3 (FL, FR, RL, RR) */
#define RADIO_TX_NODE_ID        0x00u
#define RADIO_RIM_NODE_BASE     0x10u
#define RADIO_WHEELS            4u
#define RADIO_ALL_WHEELS_MASK   0x0Fu

/* A frame counter of 0xFFFFFFFF is never sent (802.15.4: counter exhausted). */
#define RADIO_COUNTER_EXHAUSTED 0xFFFFFFFFul

/* ---- payloads (first byte = type) --------------------------------------- */
#define RADIO_PT_TRIGGER        0x01u
#define RADIO_PT_RIM_STATUS     0x10u
#define RADIO_PT_POLL           0x20u
#define RADIO_PT_DISARM         0x02u

/* Disarm: type, wheel mask. An authentic disarm for its wheel closes the
 * valve and clears its EEPROM latch (valve.h); the workshop's step after a
 * trigger, never sent by the chain on its own. */
#define RADIO_DISARM_BYTES      2u

/* The rims' replay floor reservation (rim_logic.h): a rim's persisted
 * ceiling is never more than this above the highest counter the
 * transmitter had used when the rim last reserved; the transmitter relies on
 * it to resynchronise with a rim that rebooted (docs/radio_protocol.md 4). */
#define RADIO_RX_RESERVE_BLOCK  4096ul

/* Trigger: type, event id, wheel mask (bit w = wheel w), copy byte
 * (high nibble: copies in the burst, low nibble: this copy's index;
 * RADIO_COPY_UNICAST for a unicast retry). */
#define RADIO_TRIGGER_BYTES     4u
#define RADIO_COPY_UNICAST      0x00u
#define RADIO_COPY_COUNT_SHIFT  4u
#define RADIO_COPY_INDEX_MASK   0x0Fu

/* The burst (docs/radio_protocol.md 3): RADIO_BURST_COPIES broadcast copies
 * back to back. A rim misses one copy with the link's loss p, all of them
 * with p^8: 10^-8 at 10 % loss (4 x 10^-8 per trigger of four rims), 6.6 x
 * 10^-5 at 30 %. The copy period is an upper bound of the real one: the
 * frame on air (6 octets of SHR and PHR at 250 kb/s, 32 us each; the PSDU at
 * the 1000 kb/s High Data Rate Mode, 8 us each: ATmega128RFA1 datasheet,
 * "High Data Rate Modes") plus the transmitter's TX_END -> next SLPTR
 * with the copies sealed ahead by the PREPARE (measured on the bench, 8
 * runs of test_latency: 56-60 us, 117 us after copy 1 while the TRIGGER's
 * bookkeeping finishes, 141 us when a 1 ms tick's work falls in between).
 * The PREPARE seals the first RADIO_BURST_SEALED_AHEAD copies (more would
 * delay a PREPARE that comes one sensor frame before its TRIGGER: 8 seals of
 * ~0.6 ms put the first copy 0.5 ms later); the transmitter's next 1 ms
 * ticks seal the others, one a tick, so a TRIGGER a sensor period later finds
 * all eight ready. A TRIGGER before that, and a burst not sealed ahead (no
 * PREPARE: 0.73-1.0 ms a copy), seal each later copy while the one before is
 * on air (0.42 ms of the seal's ~0.6 ms), ~0.19 ms later than the period
 * says: its rims' slots come early by up to that, which CSMA-CA absorbs. The
 * rims place their confirmation slots after the burst's end by it. */
#define RADIO_BURST_COPIES          8u
#define RADIO_BURST_SEALED_AHEAD    6u
#define RADIO_TRIGGER_PSDU_BYTES    28u     /* 14 header, 4 payload, 8 MIC, 2 FCS */
#define RADIO_PHY_HEADER_BYTES      6u      /* 4 preamble, 1 SFD, 1 PHR */
#define RADIO_PHY_HEADER_OCTET_US   32u     /* 250 kb/s */
#define RADIO_PSDU_OCTET_US         8u      /* 1000 kb/s (trx.h TRX_PSDU_RATE) */
#define RADIO_TRIGGER_AIR_US        (RADIO_PHY_HEADER_BYTES * RADIO_PHY_HEADER_OCTET_US \
                                     + RADIO_TRIGGER_PSDU_BYTES * RADIO_PSDU_OCTET_US)  /* 416 */
#define RADIO_BURST_TURNAROUND_MAX_US 150u
#define RADIO_BURST_COPY_PERIOD_US  (RADIO_TRIGGER_AIR_US + RADIO_BURST_TURNAROUND_MAX_US) /* 566 */
/* Wheel w confirms (status frame, reason CONFIRM, CSMA-CA, ACK) at
 * RADIO_CONFIRM_GUARD_MS + w x RADIO_CONFIRM_SLOT_MS after the burst's end as
 * the rim computes it from its copy's index: the guard covers the rim's 1 ms
 * tick, the slot the 46-octet status frame (6 x 32 + 46 x 8 us = 0.56 ms on
 * air), the turnaround (0.19 ms), its ACK (0.35 ms) and the 1 ms tick's
 * jitter (3 ms while the status took 1.54 ms at 250 kb/s); a CSMA-CA backoff
 * (<= 2.24 ms) may make neighbouring slots overlap: CSMA-CA keeps the
 * frames apart. */
#define RADIO_CONFIRM_GUARD_MS      1u
#define RADIO_CONFIRM_SLOT_MS       2u

struct radio_trigger {
    uint8_t event;
    uint8_t wheel_mask;
    uint8_t copies;         /* 0 = unicast */
    uint8_t copy_index;
};

/* Poll: type, wheel. The transmitter asks one rim for its status; the rim
 * answers at once, without CSMA and without ACK (the next poll is the retry).
 * Rims never transmit unasked except to confirm a trigger, so the
 * transmitter always knows when the air is free (docs/radio_protocol.md). */
#define RADIO_POLL_BYTES        2u

/* Rim status, 22 bytes: see docs/radio_protocol.md for the table. */
#define RADIO_STATUS_BYTES      22u
enum radio_status_reason {
    RADIO_STATUS_PERIODIC = 0,
    RADIO_STATUS_CONFIRM = 1,   /* valve actuated for 'event' */
    RADIO_STATUS_REJECT = 2,    /* an authentic but stale trigger was refused */
    RADIO_STATUS_BOOT = 3,
};
#define RADIO_FLAG_FIRED        0x10u   /* event field valid */
#define RADIO_FLAG_CTR_FAULT    0x20u   /* counter store unreadable: triggers refused */
#define RADIO_FLAG_SENSOR_FAULT 0x40u
#define RADIO_FLAG_BURST_DISC   0x80u
#define RADIO_VALVE_STATE_MASK  0x0Fu

struct radio_status {
    uint8_t wheel;
    uint8_t reason;
    uint8_t valve;          /* valve state (low nibble) | RADIO_FLAG_* */
    uint8_t event;
    uint16_t tyre_mbar;
    uint16_t chamber_mbar;
    uint32_t rx_floor;      /* highest transmitter counter this rim accepted */
    uint8_t rej_mic;
    uint8_t rej_replay;
    uint8_t rej_addr;
    uint8_t rej_format;
    uint8_t last_reject;
    uint16_t filt_addr;     /* dropped by the radio's filter: no address match */
    uint16_t filt_fcs;      /* dropped by the radio's filter: bad FCS */
};

/* ---- jamming: the second channel, agreed in advance ---------------------- */
/* Both ends derive it from the vehicle record's channel: 10 channels (50 MHz)
 * away, so one wide-band interferer (a 22 MHz Wi-Fi channel covers four
 * 802.15.4 channels) cannot cover both; 25 -> 15 (between Wi-Fi 1 and 6). */
#define RADIO_ALT_CHANNEL_STEP  10u
#define RADIO_ALT_CHANNEL_SPLIT 21u     /* primary >= this: alt below it */
/* Jam detection: one energy sample of the primary per 1 ms tick (PHY_RSSI,
 * "updated every 2 us in receive states", datasheet 8266 9.12.10), busy when
 * at or above the radio's own CCA mode-1 threshold (RSSI_BASE_VAL + 2 x
 * CCA_ED_THRES = -76 dBm at the reset value, 9.12.13) while no frame is being
 * received (the radio is not synchronised on one). Jammed: at least
 * RADIO_JAM_BUSY_MIN busy samples among the last RADIO_JAM_WINDOW (a duty
 * of ~40 % over 16 ms; 100 % is seen after 6 ms). The vehicle's own frames
 * are rare (~10 a second) and the radio is synchronised on them; one it
 * missed the start of (it was transmitting, or two collided) is at most
 * 1.7 ms = 2 samples: a threshold of 3 of 8 was reached on the bench by a
 * rebooted rim among its siblings' confirmations, 6 of 16 never. */
#define RADIO_JAM_WINDOW        16u
#define RADIO_JAM_BUSY_MIN      6u
#define RADIO_JAM_HOLD_MS       100u    /* on the second channel before a new look at the primary */
#define RADIO_JAM_RECENT_MS     250u    /* "jammed air" is reported this long after a detection */

struct radio_jam {
    uint8_t primary;
    uint16_t hist;          /* bit i: sample i ago was busy */
    bool on_alt;
    bool detected;          /* ever */
    uint32_t alt_since_ms;
    uint32_t last_jam_ms;
    uint16_t events;        /* detections, saturating */
};

uint8_t radio_alt_channel(uint8_t primary);
void radio_jam_init(struct radio_jam *j, uint8_t primary);
/* One sample (busy as above; ignored while on the second channel). Returns
 * true when the channel to listen and send on changed: radio_jam_channel(). */
bool radio_jam_sample(struct radio_jam *j, bool busy, uint32_t now_ms);
uint8_t radio_jam_channel(const struct radio_jam *j);
bool radio_jam_recent(const struct radio_jam *j, uint32_t now_ms);

/* ---- verdicts on a received frame (stable numbers, also on the UART) ---- */
enum radio_verdict {
    RV_OK = 0,
    RV_OVERSIZED = F154_OVERSIZED,
    RV_TRUNCATED = F154_TRUNCATED,
    RV_BAD_FCS = F154_BAD_FCS,
    RV_BAD_FORMAT = F154_BAD_FORMAT,
    RV_BAD_SEC_LEVEL = F154_BAD_SEC_LEVEL,
    RV_WRONG_PAN = 6,
    RV_WRONG_DST = 7,
    RV_UNKNOWN_SRC = 8,
    RV_BAD_MIC = 9,
    RV_REPLAY = 10,         /* authentic, counter <= highest accepted */
    RV_BAD_PAYLOAD = 11,    /* authentic, unknown type or wrong length */
    RV_AES_FAULT = 12,
    RV_NO_COUNTER = 13,     /* counter store unreadable: fail safe */
    RV_BEYOND_CEILING = 14, /* authentic, counter above the persisted ceiling:
                             * refused until the EEPROM reservation lands */
    RV_OVERHEARD = 15,      /* to another node of this vehicle (normal traffic) */
    RV_COUNT = 16,
};

/* What a receiver knows about the one peer it accepts frames from. */
struct radio_rx_ctx {
    uint16_t pan;
    uint16_t my_short;
    bool accept_broadcast;
    uint16_t peer_short;
    uint8_t peer_ext[RADIO_EXT_ADDR_BYTES];
    uint32_t highest;       /* highest accepted counter (RAM copy) */
    uint32_t ceiling;       /* accept only counters <= ceiling (persisted) */
    uint32_t wanted;        /* highest authentic counter refused by the ceiling */
    bool counter_valid;     /* false: refuse everything (RV_NO_COUNTER) */
};

struct radio_rx {
    struct f154_frame f;
    const uint8_t *payload; /* into the caller's buffer */
};

/* Extended address of a node: base with byte 0 = node id. */
void radio_node_ext_addr(const uint8_t base[RADIO_EXT_ADDR_BYTES], uint8_t node_id,
                         uint8_t out[RADIO_EXT_ADDR_BYTES]);

void radio_nonce(const uint8_t ext[RADIO_EXT_ADDR_BYTES], uint32_t counter, uint8_t level,
                 uint8_t nonce[CCM_NONCE_BYTES]);

/* Build a complete secured PSDU (FCS included) into psdu (>= 127 bytes).
 * The key must be loaded (aes128_set_key). Returns the PSDU length, or 0 if
 * the payload does not fit or the AES engine failed. */
uint8_t radio_seal(uint8_t *psdu, const struct f154_tx *hdr,
                   const uint8_t *payload, uint8_t payload_len,
                   const uint8_t self_ext[RADIO_EXT_ADDR_BYTES]);

/* Check a received PSDU in this order: length, FCS, format, level, PAN,
 * destination, source, MIC, counter (> highest, <= ceiling). On RV_OK
 * ctx->highest is advanced to the frame's counter; on RV_BEYOND_CEILING
 * ctx->wanted records it so the caller can move the ceiling. psdu is not
 * modified (level 2 does not encrypt). The payload is the caller's. */
enum radio_verdict radio_open(struct radio_rx_ctx *ctx, const uint8_t *psdu, uint8_t len,
                              bool fcs_ok, struct radio_rx *out);

/* Payload codecs; parse returns false on a wrong type or length. */
uint8_t radio_trigger_encode(uint8_t *p, const struct radio_trigger *t);
bool radio_trigger_decode(const uint8_t *p, uint8_t len, struct radio_trigger *t);
uint8_t radio_poll_encode(uint8_t *p, uint8_t wheel);
bool radio_poll_decode(const uint8_t *p, uint8_t len, uint8_t *wheel);
uint8_t radio_disarm_encode(uint8_t *p, uint8_t wheel_mask);
bool radio_disarm_decode(const uint8_t *p, uint8_t len, uint8_t *wheel_mask);
uint8_t radio_status_encode(uint8_t *p, const struct radio_status *s);
bool radio_status_decode(const uint8_t *p, uint8_t len, struct radio_status *s);

#endif /* RADIO_PROTO_H */
