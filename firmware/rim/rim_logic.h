/*
 * rim_logic.h - the rim's decision on a received frame, free of hardware:
 * the receive pipeline (radio_open), the replay floor and its EEPROM
 * reservation, and the reject statistics. rim/main.c feeds it frames from
 * the radio; the host tests feed it forged, replayed and malformed ones.
 *
 * Replay floor: the counter store (area A) holds a ceiling C, and only
 * counters H < c <= C are accepted (H = highest accepted, in RAM). At boot
 * H starts at C, so nothing accepted before a reset (all <= C) is accepted
 * again, even if the power went during an update. A background write keeps
 * C at least RIM_RX_LOW_WATER ahead of H, so triggers never wait for the
 * EEPROM (3.4 ms a byte, 8 bytes); an authentic frame beyond C (a counter
 * jump larger than the reservation) is refused and moves C, and the
 * transmitter's retry gets through once the write has landed. The same
 * holds right after boot: the rim is deaf to new counters until its boot
 * mark (3.4 ms, below) is written, and beyond the mark's window until its
 * first reservation (~32 ms) is. The transmitter learns H from the status
 * frames (rx_floor) and continues above it; its own reservation block
 * (256) is smaller than RIM_RX_LOW_WATER, so a transmitter reset does not
 * jump beyond a rim's ceiling.
 */
#ifndef RIM_LOGIC_H
#define RIM_LOGIC_H

#include <stdbool.h>
#include <stdint.h>

#include "eeprom_counter.h"
#include "radio_proto.h"
#include "vehicle_cfg.h"

#define RIM_RX_BLOCK            RADIO_RX_RESERVE_BLOCK  /* counters reserved per EEPROM update */
#define RIM_RX_LOW_WATER        2048ul  /* renew when H is this close to C */
/* Boot marks (issue 13: triggerable a few ms after a reboot). At boot the
 * rim programs one erased byte of the mark area (3.4 ms) and may then accept
 * the RIM_BOOT_WINDOW counters above its boot floor F = C + m x
 * RIM_BOOT_WINDOW (m = marks found at boot), long before its reservation
 * record (8 bytes, ~32 ms) lands; once the reservation covers F + the
 * window, the marks are erased again. The next boot finds this boot's mark,
 * so its floor lies above everything this epoch accepted: no counter is
 * accepted twice, whatever the power does (a torn mark or erase leaves a
 * byte other than 0xFF: it counts, and only raises the floor). With all
 * marks used (16 boots, each cut within ~35 ms) the rim falls back to
 * waiting for its reservation. */
#define RIM_BOOT_MARK_EE_ADDR   0x070u  /* EEPROM map: docs/radio_protocol.md 7 */
#define RIM_BOOT_MARKS          16u
#define RIM_BOOT_WINDOW         64ul
#define RIM_BOOT_MARK_ERASED    0xFFu
#define RIM_BOOT_MARK_SET       0x00u
#define RIM_REJ_SATURATED       0xFFFFu

enum rim_action {
    RIM_NONE = 0,       /* nothing to do (rejected, or not for this wheel) */
    RIM_FIRE = 1,       /* authentic trigger for this wheel: open now */
    RIM_REJECTED_STALE = 2, /* authentic but replayed/old: tell the transmitter */
    RIM_POLLED = 3,     /* authentic poll addressed to this rim: answer now */
    RIM_POLLED_STALE = 4,   /* the same with a stale counter: answer with the floor */
    RIM_DISARM = 5,     /* authentic disarm for this wheel: close, clear the latch */
};

struct rim_logic {
    struct radio_rx_ctx rx;
    struct ectr ctr;
    uint8_t wheel;
    enum ectr_load load;
    uint16_t rej[RV_COUNT];
    uint8_t last_reject;
    uint16_t accepted;
    uint8_t boot_marks;     /* marks found at boot (m) */
    uint8_t mark_step;      /* see rim_logic.c */
    uint8_t erase_index;
    uint32_t window_top;    /* F + RIM_BOOT_WINDOW once the mark landed, else 0 */
    bool own_covered;       /* the caller's own counter has persisted its boot window
                             * (the marks serve it too); true if it has none */
};

void rim_logic_init(struct rim_logic *r, const struct vehicle_cfg *cfg, uint8_t wheel,
                    uint16_t ctr_area);

/* Judge one received PSDU (len includes the FCS). On RIM_FIRE *trig holds
 * the trigger; on RIM_REJECTED_STALE it holds the stale (authentic) trigger,
 * or a wheel mask of 0 when the stale frame was no trigger. *verdict gets
 * the pipeline's verdict. */
enum rim_action rim_logic_frame(struct rim_logic *r, const uint8_t *psdu, uint8_t len,
                                bool crc_ok, struct radio_trigger *trig,
                                enum radio_verdict *verdict);

/* Background work: the boot mark, the EEPROM reservation, the marks' erase.
 * Call every main-loop pass. */
void rim_logic_poll(struct rim_logic *r);

/* The boot mark has landed: the boot window is open (for the caller's own
 * counter too). */
bool rim_logic_window_open(const struct rim_logic *r);
/* Neither the mark, the reservation nor the erase uses the EEPROM: the
 * caller's own counter store may write. */
bool rim_logic_eeprom_idle(const struct rim_logic *r);

/* Status-frame counters (saturating u8) for the four reject classes. */
uint8_t rim_logic_rej_class(const struct rim_logic *r, uint8_t cls);
#define RIM_REJ_CLASS_MIC       0u      /* bad MIC, AES fault */
#define RIM_REJ_CLASS_REPLAY    1u      /* replay, beyond ceiling, counter store fault */
#define RIM_REJ_CLASS_ADDR      2u      /* PAN, destination, source */
#define RIM_REJ_CLASS_FORMAT    3u      /* size, FCS, format, level, payload */

#endif /* RIM_LOGIC_H */
