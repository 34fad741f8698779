/*
 * fuzz_rim.c - a rim's receive path (rim/rim_logic.c over common/
 * radio_proto.c, frame802154.c, ccm.c with the software AES, and the replay
 * floor in common/eeprom_counter.c) over air-frame sequences with power cuts,
 * on a simulated EEPROM (byte write time as busy polls, a cut after a chosen
 * number of byte writes, the byte hit left with a chosen value).
 *
 * Input: byte 0: the wheel (bits 0-1); then events, op & 7 =
 *   0 a frame sealed here (radio_seal with the vehicle key): counter step
 *     s (int8; x 1024 when op bit 4 is set), payload type (trigger, poll,
 *     disarm, a rim's status, other), event, wheel mask, copies, destination
 *     (broadcast, this rim, another rim), op bit 5: sealed with a wrong key
 *   1 the last sealed frame with one byte changed (index, xor), its FCS
 *     recomputed (a changed FCS byte: reported bad, as the radio would)
 *   2 a raw PSDU: len (0..255), bytes, FCS flag
 *   3 the last sealed frame again (a replay)
 *   4 background: rim_logic_poll() (next byte) times
 *   5 power cut: after (next byte & 15) more byte writes, the byte hit gets
 *     the next byte's value; (next byte) polls; reboot (rim_logic_init)
 *
 * Invariants: a frame is accepted (verdict OK) only if it is, byte for byte,
 * one the harness sealed with the vehicle key, and its counter is above
 * every counter accepted before, across reboots (the replay floor); the rim
 * opens (RIM_FIRE) only for such a trigger whose mask has its wheel, sent
 * to broadcast or to it, and the trigger it reports is the one sealed;
 * each rejected frame adds 1 to exactly its verdict's counter, an accepted
 * one 1 to the accepted count; a power cut never corrupts the counter
 * store, and after a reboot the floor is at or above every accepted counter.
 */
#include <string.h>

#include "aes.h"
#include "eeprom_counter.h"
#include "frame802154.h"
#include "fuzz_common.h"
#include "radio_proto.h"
#include "rim_logic.h"
#include "vehicle_cfg.h"

#define EE_BYTES        4096u
#define EE_BUSY_POLLS   2u
#define CTR_AREA        VCFG_CTR_A_EE_ADDR
#define SEALED_KEPT     32u
#define JUMP            1024u

/* ---- simulated EEPROM behind eeprom_counter.c's port ------------------- */
static uint8_t ee[EE_BYTES];
static unsigned ee_busy;
static long ee_writes_left = -1;
static uint8_t ee_torn;
static bool ee_dead;

uint8_t ee_port_read(uint16_t addr) { return ee[addr % EE_BYTES]; }

bool ee_port_busy(void)
{
    if (ee_busy) {
        ee_busy--;
        return true;
    }
    return false;
}

void ee_port_write(uint16_t addr, uint8_t value)
{
    if (ee_dead) {
        return;
    }
    if (ee_writes_left == 0) {
        ee[addr % EE_BYTES] = ee_torn;
        ee_dead = true;
        return;
    }
    if (ee_writes_left > 0) {
        ee_writes_left--;
    }
    ee[addr % EE_BYTES] = value;
    ee_busy = EE_BUSY_POLLS;
}

/* ---- the bench vehicle (tests/test_rim_logic.py) ------------------------ */
static const uint8_t vehicle_key[16] = "bench-vehicle-01";
static const uint8_t wrong_key[16] = "bench-vehicle-02";
static const uint8_t eui_base[8] = { 0x00, 0x01, 0x4B, 0x43, 0x54, 0x00, 0x00, 0x02 };
#define PAN             0xCA5Eu
#define CHANNEL         25u

/* IEEE 802.15.4 FCS (section 7.2.10): CRC-16, x^16 + x^12 + x^5 + 1, LSB
 * first, init 0 (CRC-16/KERMIT), sent low byte first. */
static uint16_t crc16_kermit_bitwise(const uint8_t *d, unsigned n)
{
    uint16_t crc = 0;
    for (unsigned i = 0; i < n; i++) {
        crc ^= d[i];
        for (int b = 0; b < 8; b++) {
            crc = (uint16_t)((crc & 1u) ? (crc >> 1) ^ 0x8408u : crc >> 1);
        }
    }
    return crc;
}

static void vehicle(struct vehicle_cfg *c)
{
    uint8_t *b = (uint8_t *)c;
    b[0] = VCFG_MAGIC;
    b[1] = VCFG_VERSION;
    b[2] = CHANNEL;
    b[3] = 0;
    b[4] = (uint8_t)PAN;
    b[5] = (uint8_t)(PAN >> 8);
    memcpy(&b[6], eui_base, 8);
    memcpy(&b[14], vehicle_key, 16);
    uint16_t crc = fuzz_crc16_ccitt_false(b, VCFG_CRC_COVERED);
    b[30] = (uint8_t)(crc >> 8);
    b[31] = (uint8_t)crc;
}

struct sealed {
    uint8_t len;
    uint8_t psdu[F154_MAX_PSDU_BYTES];
    uint32_t counter;
    uint16_t dst;
    struct radio_trigger trig;
    bool is_trigger;
};

struct harness {
    struct sealed kept[SEALED_KEPT];
    unsigned n_kept;
    struct sealed last;
    uint32_t tx_counter;
    uint32_t max_accepted;      /* every accepted counter is <= this */
    bool accepted_any;
};

static const struct sealed *find_sealed(const struct harness *h, const uint8_t *p, uint8_t len)
{
    for (unsigned i = 0; i < h->n_kept && i < SEALED_KEPT; i++) {
        if (h->kept[i].len == len && memcmp(h->kept[i].psdu, p, len) == 0) {
            return &h->kept[i];
        }
    }
    return NULL;
}

static void judge(struct harness *h, struct rim_logic *r, const uint8_t *p, uint8_t len, bool crc_ok)
{
    uint16_t rej[RV_COUNT];
    memcpy(rej, r->rej, sizeof rej);
    uint16_t accepted = r->accepted;
    struct radio_trigger trig = { 0 };
    enum radio_verdict v = RV_COUNT;
    enum rim_action a = rim_logic_frame(r, p, len, crc_ok, &trig, &v);

    FUZZ_ASSERT(v < RV_COUNT, "a verdict");
    for (unsigned k = 0; k < RV_COUNT; k++) {
        uint16_t want = rej[k] + (k == (unsigned)v && v != RV_OK && rej[k] != RIM_REJ_SATURATED ? 1u : 0u);
        FUZZ_ASSERT(r->rej[k] == want, "a rejected frame is counted in exactly its verdict's class");
    }
    FUZZ_ASSERT(r->accepted == (uint16_t)(accepted + (v == RV_OK ? 1u : 0u)),
                "an accepted frame is counted once");
    if (v == RV_OK) {
        const struct sealed *s = find_sealed(h, p, len);
        if (s == NULL) {
            fprintf(stderr, "accepted, action %d, a frame the harness never sealed (%u bytes):", (int)a, len);
            for (unsigned i = 0; i < len; i++) {
                fprintf(stderr, " %02x", p[i]);
            }
            fprintf(stderr, "\n");
        }
        FUZZ_ASSERT(s != NULL, "only a frame sealed with the vehicle key is accepted");
        FUZZ_ASSERT(!h->accepted_any || s->counter > h->max_accepted,
                    "only a fresh counter is accepted (above every one accepted before, across reboots)");
        h->max_accepted = s->counter;
        h->accepted_any = true;
        if (a == RIM_FIRE) {
            FUZZ_ASSERT(s->is_trigger && (s->trig.wheel_mask & (1u << r->wheel)),
                        "the rim opens only for a trigger with its wheel");
            FUZZ_ASSERT(s->dst == F154_BROADCAST_ADDR || s->dst == RADIO_RIM_SHORT_BASE + r->wheel,
                        "the rim opens only for a trigger sent to it");
            FUZZ_ASSERT(memcmp(&trig, &s->trig, sizeof trig) == 0, "the trigger reported is the one sealed");
        }
    } else {
        FUZZ_ASSERT(a != RIM_FIRE && a != RIM_DISARM && a != RIM_POLLED, "a rejected frame is not acted on");
    }
}

static void reboot(struct rim_logic *r, const struct vehicle_cfg *cfg, uint8_t wheel, struct harness *h,
                   bool check)
{
    ee_dead = false;
    ee_writes_left = -1;
    ee_busy = 0;
    rim_logic_init(r, cfg, wheel, CTR_AREA);
    if (check) {
        FUZZ_ASSERT(r->load != ECTR_CORRUPT, "a power cut never corrupts the counter store");
        FUZZ_ASSERT(!h->accepted_any || r->rx.highest >= h->max_accepted,
                    "after a reboot the floor is at or above every accepted counter");
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    struct fuzz_in in = { data, size };
    static struct harness h;
    static struct rim_logic r;
    struct vehicle_cfg cfg;
    uint8_t tx_ext[RADIO_EXT_ADDR_BYTES];

    memset(&h, 0, sizeof h);
    memset(ee, 0xFF, sizeof ee);
    vehicle(&cfg);
    FUZZ_ASSERT(vcfg_valid(&cfg), "the bench vehicle record is valid");
    radio_node_ext_addr(cfg.eui_base, RADIO_TX_NODE_ID, tx_ext);
    uint8_t wheel = fuzz_u8(&in) & 3u;
    reboot(&r, &cfg, wheel, &h, false);

    while (in.left > 0u) {
        uint8_t op = fuzz_u8(&in);
        switch (op & 7u) {
        case 0: {
            int32_t s = (int8_t)fuzz_u8(&in) * ((op & 0x10u) ? (int32_t)JUMP : 1);
            h.tx_counter = (s < 0 && (uint32_t)-s > h.tx_counter) ? 0u : h.tx_counter + (uint32_t)s;
            uint8_t type = fuzz_u8(&in), event = fuzz_u8(&in), mask = fuzz_u8(&in), copies = fuzz_u8(&in);
            uint8_t dsel = fuzz_u8(&in) % 3u;
            uint8_t payload[RADIO_STATUS_BYTES] = { 0 };
            uint8_t plen;
            struct sealed f = { 0 };
            f.dst = dsel == 0u ? F154_BROADCAST_ADDR : (uint16_t)(RADIO_RIM_SHORT_BASE + (dsel == 1u ? wheel : (wheel + 1u) % 4u));
            switch (type % 5u) {
            case 0:
                f.trig = (struct radio_trigger){ event, mask, (uint8_t)(copies >> 4), (uint8_t)(copies & 15u) };
                plen = radio_trigger_encode(payload, &f.trig);
                f.is_trigger = true;
                break;
            case 1:
                plen = radio_poll_encode(payload, (uint8_t)(mask & 3u));
                break;
            case 2:
                plen = radio_disarm_encode(payload, mask);
                break;
            case 3:
                payload[0] = RADIO_PT_RIM_STATUS;     /* a rim's own status: not for a rim */
                plen = RADIO_STATUS_BYTES;
                break;
            default:
                payload[0] = event;
                payload[1] = mask;
                plen = (uint8_t)(1u + copies % 8u);
                break;
            }
            struct f154_tx hdr = { .ack_request = f.dst != F154_BROADCAST_ADDR, .seq = event, .pan = PAN,
                                   .dst = f.dst, .src = RADIO_TX_SHORT_ADDR, .sec_level = RADIO_SEC_LEVEL,
                                   .frame_counter = h.tx_counter };
            bool bad_key = (op & 0x20u) != 0u;
            if (bad_key) {
                aes128_set_key(wrong_key);
            }
            f.len = radio_seal(f.psdu, &hdr, payload, plen, tx_ext);
            aes128_set_key(vehicle_key);
            f.counter = h.tx_counter;
            FUZZ_ASSERT(f.len > 0u, "radio_seal");
            if (!bad_key) {
                h.kept[h.n_kept++ % SEALED_KEPT] = f;
            }
            h.last = f;
            judge(&h, &r, f.psdu, f.len, true);
            break;
        }
        case 1: {
            if (h.last.len == 0u) {
                break;
            }
            uint8_t p[F154_MAX_PSDU_BYTES];
            uint8_t n = h.last.len;
            memcpy(p, h.last.psdu, n);
            uint8_t at = (uint8_t)(fuzz_u8(&in) % n);
            p[at] ^= fuzz_u8(&in);
            /* a forger recomputes the FCS over a changed body; a changed FCS
             * is one the radio reports as bad */
            bool fcs_ok = at < n - 2u;
            if (fcs_ok) {
                uint16_t fcs = crc16_kermit_bitwise(p, n - 2u);
                p[n - 2u] = (uint8_t)fcs;
                p[n - 1u] = (uint8_t)(fcs >> 8);
            }
            judge(&h, &r, p, n, fcs_ok);
            break;
        }
        case 2: {
            uint8_t len = fuzz_u8(&in);
            uint8_t p[256];
            for (unsigned i = 0; i < len; i++) {
                p[i] = fuzz_u8(&in);
            }
            judge(&h, &r, p, len, (op & 0x10u) != 0u);
            break;
        }
        case 3:
            if (h.last.len != 0u) {
                judge(&h, &r, h.last.psdu, h.last.len, true);
            }
            break;
        case 4:
            for (uint8_t m = fuzz_u8(&in); m > 0u; m--) {
                rim_logic_poll(&r);
            }
            break;
        default: {
            ee_writes_left = fuzz_u8(&in) & 15u;
            ee_torn = fuzz_u8(&in);
            for (uint8_t m = fuzz_u8(&in); m > 0u; m--) {
                rim_logic_poll(&r);
            }
            reboot(&r, &cfg, wheel, &h, true);
            break;
        }
        }
    }
    return 0;
}
