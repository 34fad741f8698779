/*
 * fuzz_spi_link.c - the SPI trigger link's parsers (common/trigger_link.c):
 * what the transmitter does with a frame its SPI slave (transmitter/
 * spi_slave.c) hands to its main loop (transmitter/main.c spi_frame_handle:
 * tl_decode() on min(len, SPI_SLAVE_FRAME_MAX_BYTES) bytes), and what the
 * gateway does with the bytes the transmitter shifts back (tl_read_delivery,
 * tl_read_rims: the response's check and decode).
 *
 * Input: events until the input ends; op & 3 =
 *   0 a frame clocked while SS was low: len (1 byte, 0..255 as
 *     spi_slave_frame counts it), then min(len, 64) bytes
 *   1 the same, but the harness writes START, LEN and the CRC for the bytes
 *     given (CMD SEQ payload; LEN = op >> 2 capped): a well-formed frame
 *   2 a delivery read: the gateway's tl_read_delivery() with MISO = the
 *     next bytes (op bit 2: the harness makes them a well-formed 'r' frame)
 *   3 the same for tl_read_rims()
 *
 * Invariants, from trigger_link.h's frame format with a CRC-16/CCITT-FALSE
 * written here bit by bit: tl_decode() accepts exactly the frames with
 * START, LEN in 2..50 inside the bytes clocked, and the CRC over LEN..payload
 * (so no TRIGGER is acted on without it), and reports CMD, SEQ and LEN - 2;
 * a frame it accepts re-encodes (tl_encode) to the same bytes; the gateway
 * accepts a response only with a right CRC and the response command, and
 * then a decoded report re-encodes to the payload it came from; what the
 * gateway sends for a TRIGGER decodes as a TRIGGER of that event and mask.
 */
#include <string.h>

#include "fuzz_common.h"
#include "spi_slave.h"
#include "trigger_link.h"

/* trigger_link.h's format, independently. */
static bool frame_ok(const uint8_t *b, unsigned len)
{
    if (len < 6u || b[0] != TL_START || b[1] < 2u || b[1] > 2u + TL_MAX_PAYLOAD || b[1] + 4u > len) {
        return false;
    }
    uint16_t crc = fuzz_crc16_ccitt_false(&b[1], b[1] + 1u);
    return b[2u + b[1]] == (uint8_t)(crc >> 8) && b[3u + b[1]] == (uint8_t)crc;
}

static void seal(uint8_t *b, uint8_t flen)
{
    b[0] = TL_START;
    b[1] = flen;
    uint16_t crc = fuzz_crc16_ccitt_false(&b[1], flen + 1u);
    b[2u + flen] = (uint8_t)(crc >> 8);
    b[3u + flen] = (uint8_t)crc;
}

/* The transfer function the gateway's link calls: MOSI recorded, MISO from
 * the harness's buffer. */
static uint8_t miso[TL_RESP_MISO_OFFSET + TL_MAX_FRAME];
static uint8_t mosi[TL_RESP_MISO_OFFSET + TL_MAX_FRAME];
static uint8_t mosi_len;

static void xfer(const uint8_t *tx, uint8_t *rx, uint8_t len)
{
    FUZZ_ASSERT(len <= sizeof miso, "a transfer fits the link's buffers");
    memcpy(mosi, tx, len);
    mosi_len = len;
    memcpy(rx, miso, len);
}

static void check_response(uint8_t kind, bool ok, const uint8_t *resp, unsigned frame, uint8_t rsp_cmd)
{
    bool want = frame_ok(resp, frame) && resp[2] == rsp_cmd;
    uint8_t plen = (uint8_t)(resp[1] - 2u);
    if (kind == 2u) {
        want = want && plen == TL_DLV_PAYLOAD;
    } else {
        want = want && plen == TL_RIMS_PAYLOAD;
    }
    /* a short payload may fail the struct decode; a right one must pass */
    FUZZ_ASSERT(!ok || (frame_ok(resp, frame) && resp[2] == rsp_cmd),
                "the gateway takes a response only with its CRC and command");
    FUZZ_ASSERT(!want || ok, "a well-formed response of the right size is taken");
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    struct fuzz_in in = { data, size };
    struct trigger_link link;

    tl_init(&link, xfer);
    while (in.left > 0u) {
        uint8_t op = fuzz_u8(&in);
        switch (op & 3u) {
        case 0:
        case 1: {
            struct spi_slave_frame f = { 0 };
            f.len = fuzz_u8(&in);
            uint8_t n = f.len < SPI_SLAVE_FRAME_MAX_BYTES ? f.len : SPI_SLAVE_FRAME_MAX_BYTES;
            for (uint8_t i = 0; i < n; i++) {
                f.data[i] = fuzz_u8(&in);
            }
            if ((op & 3u) == 1u) {
                uint8_t flen = (uint8_t)(2u + (op >> 2) % (TL_MAX_PAYLOAD + 1u));
                if (flen + 4u <= n) {
                    seal(f.data, flen);
                }
            }
            uint8_t cmd = 0, seq = 0, plen = 0;
            bool ok = tl_decode(f.data, n, &cmd, &seq, &plen);
            FUZZ_ASSERT(ok == frame_ok(f.data, n), "tl_decode accepts exactly the well-formed frames");
            if (ok) {
                FUZZ_ASSERT(cmd == f.data[2] && seq == f.data[3] && plen == f.data[1] - 2u,
                            "tl_decode reports CMD, SEQ and the payload length");
                uint8_t again[TL_MAX_FRAME];
                uint8_t m = tl_encode(again, cmd, seq, &f.data[TL_PAYLOAD_OFFSET], plen);
                FUZZ_ASSERT(m == plen + TL_OVERHEAD_BYTES && memcmp(again, f.data, m) == 0,
                            "an accepted frame re-encodes to the same bytes");
            }
            break;
        }
        default: {
            uint8_t kind = op & 3u;
            unsigned frame = TL_OVERHEAD_BYTES + (kind == 2u ? TL_DLV_PAYLOAD : TL_RIMS_PAYLOAD);
            uint8_t rsp_cmd = kind == 2u ? TL_RSP_DLV : TL_RSP_RIMS;
            memset(miso, 0, sizeof miso);
            for (unsigned i = 0; i < frame; i++) {
                miso[TL_RESP_MISO_OFFSET + i] = fuzz_u8(&in);
            }
            uint8_t *resp = &miso[TL_RESP_MISO_OFFSET];
            if (op & 4u) {
                resp[2] = rsp_cmd;
                seal(resp, (uint8_t)(frame - 4u));
            }
            uint8_t payload[TL_MAX_PAYLOAD];
            bool ok;
            if (kind == 2u) {
                struct tl_delivery d;
                ok = tl_read_delivery(&link, &d);
                if (ok) {
                    uint8_t m = tl_delivery_encode(payload, &d);
                    FUZZ_ASSERT(m == TL_DLV_PAYLOAD && memcmp(payload, &resp[TL_PAYLOAD_OFFSET], m) == 0,
                                "a delivery report re-encodes to its payload");
                }
            } else {
                struct tl_rims r;
                ok = tl_read_rims(&link, &r);
                if (ok) {
                    uint8_t m = tl_rims_encode(payload, &r);
                    FUZZ_ASSERT(m == TL_RIMS_PAYLOAD && memcmp(payload, &resp[TL_PAYLOAD_OFFSET], m) == 0,
                                "a rims report re-encodes to its payload");
                }
            }
            check_response(kind, ok, resp, frame, rsp_cmd);
            /* the request the gateway clocked out is a well-formed read */
            FUZZ_ASSERT(frame_ok(mosi, mosi_len) && mosi[2] == (kind == 2u ? TL_CMD_READ_DLV : TL_CMD_READ_RIMS),
                        "the gateway's read request is well-formed");
            /* and a TRIGGER it sends decodes as that trigger */
            uint8_t event = fuzz_u8(&in), mask = fuzz_u8(&in);
            uint8_t seq = tl_send_trigger(&link, event, mask);
            uint8_t cmd, s, plen;
            FUZZ_ASSERT(tl_decode(mosi, mosi_len, &cmd, &s, &plen) && cmd == TL_CMD_TRIGGER && s == seq
                        && plen == TL_TRIGGER_PAYLOAD && mosi[4] == event && mosi[5] == mask,
                        "the gateway's TRIGGER frame carries its event and mask");
            break;
        }
        }
    }
    return 0;
}
