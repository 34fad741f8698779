/*
 * trx24.c - ATmega128RFA1 transceiver (TRX24).
 *
 * Follows the ATmega128RFA1 datasheet (Atmel 8266), chapter 9 "Low-Power 2.4 GHz
 * Transceiver", and IEEE 802.15.4-2006 for the frame format, CSMA-CA and ACKs.
 * Registers 0x139 (TRXPR) .. 0x1FF (TRXFBEND) lie above simavr's I/O table and
 * reach this module through memhook.c; frames travel through air.c.
 *
 * Modelled
 *  - identity registers (PART_NUM 0x83, VERSION_NUM, MAN_ID_0/1), reset values.
 *  - State machine, TRX_STATUS / TRX_STATE.TRX_CMD, with the transition times of
 *    /work/shared/reference/timing.md: reset (MCU reset or TRXPR.TRXRST) ->
 *    TRX_OFF 37 us, SLEEP -> TRX_OFF 240 us (AWAKE IRQ), TRX_OFF -> PLL_ON /
 *    RX_ON / RX_AACK_ON / TX_ARET_ON 110 us (PLL_LOCK IRQ), between the on states
 *    and back to TRX_OFF 1 us; TRX_STATUS reads STATE_TRANSITION_IN_PROGRESS
 *    (0x1F) meanwhile. FORCE_TRX_OFF and FORCE_PLL_ON abort any transaction;
 *    other commands given in a BUSY state are carried out when it ends (in
 *    BUSY_RX_AACK after the frame and its ACK: 9.4.2.2, State Control); a
 *    command during a transition is carried out after it. TRXPR.SLPTR: rising
 *    edge in TRX_OFF -> SLEEP, falling edge in SLEEP -> wake up; rising edge in
 *    PLL_ON / TX_ARET_ON (like TX_START) starts a transmission.
 *  - Frame buffer TRXFBST..TRXFBEND: TX: 0x180 holds the PHR (frame length,
 *    FCS included), the PSDU follows; RX: the PSDU from 0x180, the length in
 *    TST_RX_LENGTH, the LQI after the PSDU. TX_AUTO_CRC_ON (TRX_CTRL_1 bit 5,
 *    reset 1): the last two PSDU bytes are replaced on air by the FCS, CRC-16
 *    ITU-T x^16+x^12+x^5+1 (LSB first, init 0, low byte first). RX_CRC_VALID is
 *    PHY_RSSI bit 7.
 *  - Basic TX: SLPTR/TX_START -> BUSY_TX, first preamble bit 16 us later, frame
 *    (len + 6) x 32 us, TX_END at the end of the frame, PLL_ON 32 us after it.
 *  - Basic RX (RX_ON): BUSY_RX and RX_START after the PHR (t0 + 192 us), AMI
 *    after the MAC header if the frame passes the filter, RX_END at the end
 *    (whatever the FCS), PHY_ED_LEVEL of the frame, LQI.
 *  - High Data Rate Modes (ATmega128RFA1 datasheet 8266, "High Data Rate
 *    Modes"; ATmega2564RFR2 42073A 9.8.2): TRX_CTRL_2.OQPSK_DATA_RATE (bits
 *    1:0, reset 0) sets the PSDU's rate of every frame sent, 250 / 500 / 1000
 *    / 2000 kb/s; SHR and PHR stay at 250 kb/s, so a frame lasts 192 us +
 *    len x (32 us >> rate) (air.h). A receiver set to another rate sees
 *    RX_START but not the PSDU (FCS fails: reason=crc), nor one below its
 *    rate's sensitivity (-100 / -96 / -94 / -86 dBm, 42073A Table 9-27).
 *  - IRQs: IRQ_STATUS bits are set by their event whatever IRQ_MASK says;
 *    with the mask bit set the event also raises its own vector (TRX24_PLL_LOCK
 *    57 .. TRX24_AWAKE 64); executing the vector clears the bit, so does writing
 *    a 1 to it. Unmasking a set bit raises its vector.
 *  - RX_AACK_ON: frame filter (IEEE 802.15.4-2006 7.5.6.2: frame type, frame
 *    version per AACK_FVN_MODE, destination PAN ID and short/extended address
 *    or broadcast, beacon source PAN, frames without destination for a PAN
 *    coordinator (AACK_I_AM_COORD)); AACK_PROM_MODE accepts every frame (RX_END
 *    even with a bad FCS, no ACK). RX_END only for a frame that passes the
 *    filter with a valid FCS (TRAC_STATUS SUCCESS). An ACK (5-byte MPDU, same
 *    sequence number, frame pending = AACK_SET_PD for a MAC data request command)
 *    starts 12 symbols (aTurnaroundTime, 192 us) after the frame's end, or 2
 *    symbols with AACK_ACK_TIME, unless AACK_DIS_ACK, broadcast, or no ACK request.
 *  - TX_ARET_ON: unslotted CSMA-CA (IEEE 802.15.4-2006 7.5.1.4): NB = 0, BE =
 *    MIN_BE; delay random(2^BE - 1) x aUnitBackoffPeriod (20 symbols = 320 us);
 *    CCA over 8 symbols; busy: NB++, BE = min(BE + 1, MAX_BE), give up with
 *    CHANNEL_ACCESS_FAILURE when NB > MAX_CSMA_RETRIES; idle: the frame starts
 *    16 us after the CCA. With the ACK request bit, the radio listens for an
 *    ACK whose PHR arrives within macAckWaitDuration (54 symbols = 864 us) from
 *    the end of the frame, with the frame's sequence number; none: retry with
 *    a new CSMA-CA up to MAX_FRAME_RETRIES times, then NO_ACK. TRAC_STATUS is
 *    INVALID while the transaction runs, then SUCCESS / SUCCESS_DATA_PENDING /
 *    CHANNEL_ACCESS_FAILURE / NO_ACK; TX_END at the end of the transaction.
 *    MAX_CSMA_RETRIES = 7: no CSMA-CA, a single attempt. The backoff generator
 *    is seeded by CSMA_SEED_0/1 (a write reseeds it; deterministic).
 *  - CCA (PHY_CC_CCA.CCA_REQUEST in RX_ON): over 8 symbols, mode 1 energy above
 *    RSSI_BASE_VAL + 2 x CCA_ED_THRES (RSSI_BASE_VAL = -90 dBm), mode 2 carrier
 *    sense (an IEEE 802.15.4 signal), mode 0 = either, mode 3 = both; result in
 *    TRX_STATUS CCA_DONE/CCA_STATUS, CCA_ED_DONE IRQ. ED (a write to
 *    PHY_ED_LEVEL in RX_ON): 8 symbols, PHY_ED_LEVEL = P - RSSI_BASE_VAL (0..84).
 *    PHY_RSSI.RSSI = (P - RSSI_BASE_VAL) / 3 + 1 (0..28) at the read; RND_VALUE
 *    two random bits.
 *  - Channel PHY_CC_CCA.CHANNEL 11..26; PHY_TX_PWR.TX_PWR +3.5 .. -16.5 dBm.
 *  - AES (9.8.8): AES_KEY / AES_STATE 16-byte buffers with auto-incremented
 *    address counters (reset by reading AES_CTRL or at the end of a run);
 *    AES_CTRL.AES_REQUEST starts a run of 24 us (AES_DONE in AES_STATUS, AES_READY
 *    vector 70 with AES_IM). ECB encryption and decryption (decryption takes
 *    the last round key as its key, as the datasheet says); reading AES_KEY
 *    returns the last round key of the preceding run, the key written stays
 *    in use. CBC (AES_MODE = 1): the state is XORed with the preceding run's
 *    result before encryption. Accessing AES_STATE/AES_KEY during a run sets
 *    AES_ER and is ignored.
 *
 * Deviations
 *  - The PSDU is taken from the frame buffer when the transmission is decided
 *    (TX start, or the CCA in TX_ARET): writing the buffer after that does not
 *    change the frame on air. The radio reads it as it sends it (ATmega2564RFR2
 *    datasheet 42073A, 9.7.2 "Frame Transmit Procedure": write and transmission
 *    "can be run in parallel"): a write during the SHR would go out. The
 *    ATmega128RFA1's own text (8266A, 9.3.1.2 "Frame Buffer Access") says only
 *    that the buffer is overwritten by a received frame or a write, nothing
 *    on writes during a transmission; the firmware writes the whole frame
 *    before TX_START, so nothing here depends on it.
 *  - A received PSDU is written to the frame buffer at the frame's end, not
 *    byte by byte ("stored continuously", ATmega128RFA1 datasheet 9.4.1.2.4);
 *    in RX_AACK only frames that get RX_END are written.
 *  - A rising SLPTR during a state transition (STATE_TRANSITION_IN_PROGRESS) is
 *    dropped: the datasheet says not to start a state change then (42073A,
 *    TRX_STATE) and does not say what happens.
 *  - PLL_ON in basic mode's BUSY_RX aborts the reception (RX_END never
 *    comes): the datasheet says nothing of a command there (9.4.1.2.4); it
 *    states the delay only for BUSY_RX_AACK, where it is modelled.
 *  - LQI is 255 for an intact frame and 64 for a damaged one; no correlator.
 *  - PLL_UNLOCK never occurs; channel changes take effect at once.
 *  - Slotted operation, antenna diversity, RX_SAFE_MODE, TX_ARET data pending
 *    handling beyond the ACK's bit, the high data rates' reduced ACK time and
 *    ED duration, the configurable SFD as a rate signal, the symbol counter,
 *    SLPTR in RX states (RX_*_NOCLK) and the battery monitor are not modelled.
 *  - CBC decryption uses the same chaining rule as encryption (XOR with the
 *    preceding result, after the block cipher): the datasheet only specifies
 *    CBC for encryption.
 */
#include <stdlib.h>
#include <string.h>
#include "trx24.h"
#include "air.h"
#include <simavr/sim_cycle_timers.h>
#include <simavr/sim_irq.h>

#define R(addr) ((addr) - TRX24_ADDR_LO)
#define REG(t, a) ((t)->reg[R(a)])

enum {
	TRXPR_ADDR = 0x139, AES_CTRL_ADDR = 0x13C, AES_STATUS_ADDR = 0x13D,
	AES_STATE_ADDR = 0x13E, AES_KEY_ADDR = 0x13F, TRX_STATUS_ADDR = 0x141,
	TRX_STATE_ADDR = 0x142, TRX_CTRL_0_ADDR = 0x143, TRX_CTRL_1_ADDR = 0x144,
	PHY_TX_PWR_ADDR = 0x145, PHY_RSSI_ADDR = 0x146, PHY_ED_LEVEL_ADDR = 0x147,
	PHY_CC_CCA_ADDR = 0x148, CCA_THRES_ADDR = 0x149, RX_CTRL_ADDR = 0x14A,
	SFD_VALUE_ADDR = 0x14B, TRX_CTRL_2_ADDR = 0x14C, ANT_DIV_ADDR = 0x14D,
	IRQ_MASK_ADDR = 0x14E, IRQ_STATUS_ADDR = 0x14F, VREG_CTRL_ADDR = 0x150,
	BATMON_ADDR = 0x151, XOSC_CTRL_ADDR = 0x152, RX_SYN_ADDR = 0x155,
	XAH_CTRL_1_ADDR = 0x157, PART_NUM_ADDR = 0x15C, VERSION_NUM_ADDR = 0x15D,
	MAN_ID_0_ADDR = 0x15E, MAN_ID_1_ADDR = 0x15F, SHORT_ADDR_1_ADDR = 0x161,
	PAN_ID_0_ADDR = 0x162, PAN_ID_1_ADDR = 0x163, IEEE_ADDR_0_ADDR = 0x164,
	XAH_CTRL_0_ADDR = 0x16C, CSMA_SEED_0_ADDR = 0x16D, CSMA_SEED_1_ADDR = 0x16E,
	CSMA_BE_ADDR = 0x16F, TST_RX_LENGTH_ADDR = 0x17B, TRXFBST_ADDR = 0x180,
};

/* TRX_STATUS values */
enum {
	ST_P_ON = 0x00, ST_BUSY_RX = 0x01, ST_BUSY_TX = 0x02, ST_RX_ON = 0x06, ST_TRX_OFF = 0x08,
	ST_PLL_ON = 0x09, ST_SLEEP = 0x0F, ST_BUSY_RX_AACK = 0x11, ST_BUSY_TX_ARET = 0x12,
	ST_RX_AACK_ON = 0x16, ST_TX_ARET_ON = 0x19, ST_TRANSITION = 0x1F,
};
/* TRX_CMD values */
enum {
	CMD_NOP = 0x00, CMD_TX_START = 0x02, CMD_FORCE_TRX_OFF = 0x03, CMD_FORCE_PLL_ON = 0x04,
	CMD_RX_ON = 0x06, CMD_TRX_OFF = 0x08, CMD_PLL_ON = 0x09, CMD_RX_AACK_ON = 0x16,
	CMD_TX_ARET_ON = 0x19,
};
enum {
	TRAC_SUCCESS = 0, TRAC_SUCCESS_DATA_PENDING = 1, TRAC_CHANNEL_ACCESS_FAILURE = 3,
	TRAC_NO_ACK = 5, TRAC_INVALID = 7,
};
/* IRQ_STATUS bits */
enum { IRQ_PLL_LOCK = 0, IRQ_PLL_UNLOCK, IRQ_RX_START, IRQ_RX_END, IRQ_CCA_ED_DONE, IRQ_AMI,
	IRQ_TX_END, IRQ_AWAKE };

#define VECTOR_PLL_LOCK       57     /* iom128rfa1.h TRX24_PLL_LOCK_vect_num .. */
#define VECTOR_AES_READY      70
#define US(x)                 ((uint64_t)(x) * (BENCH_F_CPU_HZ / 1000000u))
#define SYM                   AIR_SYMBOL_CYC
#define T_RESET_TO_OFF        US(37)
#define T_SLEEP_TO_OFF        US(240)
#define T_OFF_TO_ON           US(110)
#define T_ON_TO_ON            US(1)
#define T_TX_START            US(16)      /* PLL_ON -> BUSY_TX: first preamble bit */
#define TRX_CTRL_2_OQPSK_DATA_RATE_MASK 0x03u  /* 0: 250 kb/s (IEEE 802.15.4), 1: 500, 2: 1000, 3: 2000 */
#define TRX_CTRL_2_WRITABLE   0x83u       /* RX_SAFE_MODE (7), OQPSK_DATA_RATE (1:0) */
#define T_TX_RAMP_DOWN        US(32)      /* BUSY_TX -> PLL_ON after the frame */
#define T_BACKOFF_UNIT        (20 * SYM)  /* aUnitBackoffPeriod */
#define T_CCA                 (8 * SYM)
#define T_TURNAROUND          (12 * SYM)  /* aTurnaroundTime */
#define T_ACK_WAIT            (54 * SYM)  /* macAckWaitDuration */
#define T_AES                 US(24)
#define RSSI_BASE_DBM         (-90.0)

#define TRX_CTRL_1_RESET      0x20        /* TX_AUTO_CRC_ON */
#define PHY_TX_PWR_RESET      0xC0
#define PHY_CC_CCA_RESET      0x2B        /* CCA mode 1, channel 11 */
#define CCA_THRES_RESET       0xC7
#define SFD_VALUE_RESET       0xA7        /* IEEE 802.15.4 SFD */
#define XAH_CTRL_0_RESET      0x38        /* MAX_FRAME_RETRIES 3, MAX_CSMA_RETRIES 4 */
#define CSMA_SEED_1_RESET     0x42        /* AACK_FVN_MODE 1 */
#define CSMA_BE_RESET         0x53        /* macMaxBE 5, macMinBE 3 */
#define ADDR_UNSET            0xFF

static const double tx_pwr_dbm[16] = {
	3.5, 3.3, 2.8, 2.3, 1.8, 1.2, 0.5, -0.5, -1.5, -2.5, -3.5, -4.5, -6.5, -8.5, -11.5, -16.5,
};

/* tx_phase */
enum { TXP_NONE, TXP_BASIC_FRAME, TXP_BASIC_RAMP, TXP_BACKOFF, TXP_CCA, TXP_ARET_FRAME,
	TXP_ACK_FRAME };

static uint64_t now_of(trx24_t *t) { return t->chip->avr->cycle; }
static int ifloor(double x) { int i = (int)x; return x < i ? i - 1 : i; }

/* ---------------------------------------------------------------- CRC --- */

uint16_t trx24_crc16(const uint8_t *p, int n)
{
	uint16_t crc = 0;
	for (int i = 0; i < n; i++) {
		crc ^= p[i];
		for (int k = 0; k < 8; k++)
			crc = (crc & 1) ? (uint16_t)((crc >> 1) ^ 0x8408) : (uint16_t)(crc >> 1);
	}
	return crc;
}

/* --------------------------------------------------------------- IRQs --- */

static void irq(trx24_t *t, int bit)
{
	REG(t, IRQ_STATUS_ADDR) |= (uint8_t)(1u << bit);
	if (REG(t, IRQ_MASK_ADDR) & (1u << bit))
		avr_raise_interrupt(t->chip->avr, &t->vec[bit]);
}

/* the core took the vector: its flag is cleared */
static void vector_running(struct avr_irq_t *i, uint32_t value, void *param)
{
	trx24_t *t = param;
	if (!value)
		return;
	for (int bit = 0; bit < TRX24_NIRQ; bit++)
		if (i == &t->vec[bit].irq[AVR_INT_IRQ_RUNNING])
			REG(t, IRQ_STATUS_ADDR) &= (uint8_t)~(1u << bit);
}

/* ------------------------------------------------------- state helpers --- */

static int is_off_state(uint8_t s)
{
	return s == ST_P_ON || s == ST_TRX_OFF || s == ST_SLEEP;
}

static void update_on(trx24_t *t)
{
	int on = !(is_off_state(t->state) ||
			(t->state == ST_TRANSITION && is_off_state(t->target)));
	if (t->chip->status != CHIP_OK)
		on = 0;
	if (on != t->radio_on) {
		t->radio_on = on;
		air_radio_on(on);
	}
}

static void set_state(trx24_t *t, uint8_t s)
{
	t->state = s;
	update_on(t);
}

static int channel(trx24_t *t) { return REG(t, PHY_CC_CCA_ADDR) & 0x1F; }
static double tx_dbm(trx24_t *t) { return tx_pwr_dbm[REG(t, PHY_TX_PWR_ADDR) & 0x0F]; }

static avr_cycle_count_t tm_state(avr_t *avr, avr_cycle_count_t when, void *param);
static avr_cycle_count_t tm_tx(avr_t *avr, avr_cycle_count_t when, void *param);
static avr_cycle_count_t tm_rx(avr_t *avr, avr_cycle_count_t when, void *param);
static avr_cycle_count_t tm_cca(avr_t *avr, avr_cycle_count_t when, void *param);
static avr_cycle_count_t tm_ackwait(avr_t *avr, avr_cycle_count_t when, void *param);
static avr_cycle_count_t tm_aes(avr_t *avr, avr_cycle_count_t when, void *param);
static void command(trx24_t *t, uint8_t cmd, uint64_t now);

static void timer_at(trx24_t *t, uint64_t abs, avr_cycle_timer_t fn)
{
	avr_t *avr = t->chip->avr;
	avr_cycle_timer_register(avr, abs > avr->cycle ? abs - avr->cycle : 0, fn, t);
}

static void cancel(trx24_t *t, avr_cycle_timer_t fn)
{
	avr_cycle_timer_cancel(t->chip->avr, fn, t);
}

static void abort_rx(trx24_t *t)
{
	t->rx_serial = 0;
	t->rx_for_ack = 0;
	cancel(t, tm_rx);
}

static void abort_all(trx24_t *t)
{
	abort_rx(t);
	cancel(t, tm_tx);
	cancel(t, tm_ackwait);
	cancel(t, tm_cca);
	t->tx_phase = TXP_NONE;
	t->ack_pending = 0;
	t->pending_cmd = 0;
	t->ed_running = 0;
}

static void transition(trx24_t *t, uint8_t target, uint64_t dt, uint64_t now)
{
	abort_rx(t);
	t->target = target;
	t->trans_irq = -1;
	set_state(t, ST_TRANSITION);
	timer_at(t, now + dt, tm_state);
}

/* a BUSY state ended: go to `s`, then carry out a postponed command */
static void settle(trx24_t *t, uint8_t s, uint64_t now)
{
	set_state(t, s);
	uint8_t cmd = t->pending_cmd;
	t->pending_cmd = 0;
	if (cmd)
		command(t, cmd, now);
}

static avr_cycle_count_t tm_state(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	trx24_t *t = param;
	if (t->state != ST_TRANSITION)
		return 0;
	int which = t->trans_irq;
	t->trans_irq = -1;
	set_state(t, t->target);
	if (which >= 0)
		irq(t, which);
	settle(t, t->state, when);     /* a command given during the transition */
	return 0;
}

/* -------------------------------------------------------- transmission --- */

/* TRX_CTRL_2.OQPSK_DATA_RATE: the PSDU's rate of every frame this radio
 * sends (ACKs too) and the one it can receive (air.h). */
static int data_rate(const trx24_t *t)
{
	return REG(t, TRX_CTRL_2_ADDR) & TRX_CTRL_2_OQPSK_DATA_RATE_MASK;
}

int trx24_data_rate(const trx24_t *t)
{
	return t ? data_rate(t) : 0;
}

static void snapshot_tx(trx24_t *t)
{
	int len = REG(t, TRXFBST_ADDR) & 0x7F;
	t->tx_len = len;
	memcpy(t->tx_psdu, &REG(t, TRXFBST_ADDR + 1), (size_t)(len > 127 ? 127 : len));
	if ((REG(t, TRX_CTRL_1_ADDR) & 0x20) && len >= 2) {
		uint16_t fcs = trx24_crc16(t->tx_psdu, len - 2);
		t->tx_psdu[len - 2] = (uint8_t)fcs;
		t->tx_psdu[len - 1] = (uint8_t)(fcs >> 8);
	}
}

static void send_now(trx24_t *t, uint64_t t0, const uint8_t *psdu, int len)
{
	air_frame_t *f = air_transmit(t->chip, t0, channel(t), psdu, len, tx_dbm(t), data_rate(t));
	t->tx_end_cyc = f->t_end;
}

static void start_basic_tx(trx24_t *t, uint64_t now)
{
	set_state(t, ST_BUSY_TX);
	snapshot_tx(t);
	send_now(t, now + T_TX_START, t->tx_psdu, t->tx_len);
	t->tx_phase = TXP_BASIC_FRAME;
	timer_at(t, t->tx_end_cyc, tm_tx);
}

static uint64_t next_random(trx24_t *t)
{
	uint64_t x = (t->rng += 0x9E3779B97F4A7C15ull);
	x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
	x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
	return x ^ (x >> 31);
}

static void reseed(trx24_t *t)
{
	t->rng = ((uint64_t)(REG(t, CSMA_SEED_1_ADDR) & 7) << 8 | REG(t, CSMA_SEED_0_ADDR)) *
			0x100000001B3ull + 0xCBF29CE484222325ull;
}

static int max_csma(trx24_t *t) { return (REG(t, XAH_CTRL_0_ADDR) >> 1) & 7; }
static int max_frame_retries(trx24_t *t) { return REG(t, XAH_CTRL_0_ADDR) >> 4; }
static int min_be(trx24_t *t) { return REG(t, CSMA_BE_ADDR) & 0x0F; }
static int max_be(trx24_t *t) { return REG(t, CSMA_BE_ADDR) >> 4; }

static void aret_backoff(trx24_t *t, uint64_t now)
{
	uint64_t units = t->aret_be ? next_random(t) % (1ull << t->aret_be) : 0;
	t->tx_phase = TXP_BACKOFF;
	timer_at(t, now + units * T_BACKOFF_UNIT, tm_tx);
}

static void aret_attempt(trx24_t *t, uint64_t now)
{
	if (max_csma(t) == 7) {
		/* no CSMA-CA: transmit at once */
		snapshot_tx(t);
		send_now(t, now + T_TX_START, t->tx_psdu, t->tx_len);
		t->tx_phase = TXP_ARET_FRAME;
		timer_at(t, t->tx_end_cyc, tm_tx);
		return;
	}
	t->aret_nb = 0;
	t->aret_be = min_be(t);
	aret_backoff(t, now);
}

static void start_aret(trx24_t *t, uint64_t now)
{
	set_state(t, ST_BUSY_TX_ARET);
	t->trac = TRAC_INVALID;
	t->aret_retries = 0;
	aret_attempt(t, now);
}

static void aret_finish(trx24_t *t, uint8_t trac, uint64_t now)
{
	t->trac = trac;
	t->tx_phase = TXP_NONE;
	abort_rx(t);
	cancel(t, tm_ackwait);
	irq(t, IRQ_TX_END);
	settle(t, ST_TX_ARET_ON, now);
}

static void aret_no_ack(trx24_t *t, uint64_t now)
{
	if (max_csma(t) == 7 || t->aret_retries >= max_frame_retries(t)) {
		aret_finish(t, TRAC_NO_ACK, now);
		return;
	}
	t->aret_retries++;
	aret_attempt(t, now);
}

static int cca_idle(trx24_t *t, uint64_t a, uint64_t b)
{
	int carrier;
	double p = air_energy_dbm(t->chip->index, channel(t), a, b, &carrier);
	int ed = ifloor(p - RSSI_BASE_DBM);
	REG(t, PHY_ED_LEVEL_ADDR) = (uint8_t)(ed < 0 ? 0 : ed > 84 ? 84 : ed);
	int energy = p >= RSSI_BASE_DBM + 2.0 * (REG(t, CCA_THRES_ADDR) & 0x0F);
	int busy;
	switch ((REG(t, PHY_CC_CCA_ADDR) >> 5) & 3) {
	case 0: busy = carrier || energy; break;
	case 1: busy = energy; break;
	case 2: busy = carrier; break;
	default: busy = carrier && energy; break;
	}
	return !busy;
}

static avr_cycle_count_t tm_tx(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	trx24_t *t = param;
	switch (t->tx_phase) {
	case TXP_BASIC_FRAME:
		irq(t, IRQ_TX_END);
		t->tx_phase = TXP_BASIC_RAMP;
		return when + T_TX_RAMP_DOWN;
	case TXP_BASIC_RAMP:
		t->tx_phase = TXP_NONE;
		settle(t, ST_PLL_ON, when);
		return 0;
	case TXP_BACKOFF:
		t->tx_phase = TXP_CCA;
		return when + T_CCA;
	case TXP_CCA:
		if (cca_idle(t, when - T_CCA, when)) {
			snapshot_tx(t);
			send_now(t, when + T_TX_START, t->tx_psdu, t->tx_len);
			t->tx_phase = TXP_ARET_FRAME;
			return t->tx_end_cyc;
		}
		t->aret_nb++;
		if (t->aret_be < max_be(t))
			t->aret_be++;
		if (t->aret_nb > max_csma(t)) {
			aret_finish(t, TRAC_CHANNEL_ACCESS_FAILURE, when);
			return 0;
		}
		aret_backoff(t, when);
		return 0;
	case TXP_ARET_FRAME: {
		/* ACK requested (frame control bit 5)? */
		int ack = t->tx_len >= 3 && (t->tx_psdu[0] & 0x20);
		if (!ack) {
			aret_finish(t, TRAC_SUCCESS, when);
			return 0;
		}
		t->aret_seq = t->tx_psdu[2];
		t->tx_phase = TXP_NONE;
		t->rx_for_ack = 1;
		t->ack_deadline = when + T_ACK_WAIT;
		timer_at(t, t->ack_deadline, tm_ackwait);
		return 0;
	}
	case TXP_ACK_FRAME:
		t->tx_phase = TXP_NONE;
		t->ack_pending = 0;
		irq(t, IRQ_TX_END);        /* the automatic ACK has been sent */
		settle(t, ST_RX_AACK_ON, when);
		return 0;
	default:
		return 0;
	}
}

static avr_cycle_count_t tm_ackwait(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	trx24_t *t = param;
	if (t->state != ST_BUSY_TX_ARET || !t->rx_for_ack)
		return 0;
	if (t->rx_serial && t->tx_phase == 0 && t->rx_for_ack == 2)
		return 0;       /* an ACK's PHR arrived in time: its end decides */
	t->rx_for_ack = 0;
	abort_rx(t);
	aret_no_ack(t, when);
	return 0;
}

/* ------------------------------------------------------------ reception --- */

static int listening(trx24_t *t)
{
	if (t->chip->status != CHIP_OK)
		return 0;
	if (t->state == ST_RX_ON || t->state == ST_RX_AACK_ON)
		return 1;
	return t->state == ST_BUSY_TX_ARET && t->rx_for_ack == 1;
}

typedef struct mhr {
	int type, version, ack_req, pending, dst_mode, src_mode, panid_comp;
	int len;                /* MHR bytes, -1 malformed */
	uint16_t dst_pan, src_pan;
	const uint8_t *dst, *src;
} mhr_t;

static void parse_mhr(const uint8_t *p, int len, mhr_t *m)
{
	memset(m, 0, sizeof *m);
	m->len = -1;
	if (len < 3)
		return;
	uint16_t fcf = (uint16_t)(p[0] | p[1] << 8);
	m->type = fcf & 7;
	m->pending = (fcf >> 4) & 1;
	m->ack_req = (fcf >> 5) & 1;
	m->panid_comp = (fcf >> 6) & 1;
	m->dst_mode = (fcf >> 10) & 3;
	m->version = (fcf >> 12) & 3;
	m->src_mode = (fcf >> 14) & 3;
	if (m->dst_mode == 1 || m->src_mode == 1)
		return;
	int o = 3;
	if (m->dst_mode) {
		if (o + 2 > len) return;
		m->dst_pan = (uint16_t)(p[o] | p[o + 1] << 8);
		o += 2;
		m->dst = p + o;
		o += m->dst_mode == 2 ? 2 : 8;
	}
	if (m->src_mode) {
		if (!m->panid_comp || !m->dst_mode) {
			if (o + 2 > len) return;
			m->src_pan = (uint16_t)(p[o] | p[o + 1] << 8);
			o += 2;
		} else {
			m->src_pan = m->dst_pan;
		}
		m->src = p + o;
		o += m->src_mode == 2 ? 2 : 8;
	}
	if (o > len)
		return;
	m->len = o;
}

/* IEEE 802.15.4-2006 7.5.6.2 third-level filtering, as the datasheet applies it */
static int filter_pass(trx24_t *t, const mhr_t *m)
{
	if (m->len < 0)
		return 0;
	uint16_t pan = (uint16_t)(REG(t, PAN_ID_0_ADDR) | REG(t, PAN_ID_1_ADDR) << 8);
	uint16_t me = (uint16_t)(REG(t, SHORT_ADDR_0_ADDR) | REG(t, SHORT_ADDR_1_ADDR) << 8);
	int fvn = REG(t, CSMA_SEED_1_ADDR) >> 6;
	if (fvn < 3 && m->version > fvn)
		return 0;
	if (m->type > 3 || m->type == 2)
		return 0;       /* reserved types and ACK frames */
	if (m->dst_mode) {
		if (m->dst_pan != 0xFFFF && m->dst_pan != pan)
			return 0;
		if (m->dst_mode == 2) {
			uint16_t d = (uint16_t)(m->dst[0] | m->dst[1] << 8);
			if (d != 0xFFFF && d != me)
				return 0;
		} else if (memcmp(m->dst, &REG(t, IEEE_ADDR_0_ADDR), 8)) {
			return 0;
		}
	}
	if (m->type == 0)    /* beacon */
		return pan == 0xFFFF || m->src_pan == pan;
	if (!m->dst_mode) {
		/* only a PAN coordinator accepts frames without a destination */
		return (REG(t, CSMA_SEED_1_ADDR) & 0x08) && m->src_mode && m->src_pan == pan;
	}
	return 1;
}

static int is_broadcast(const mhr_t *m)
{
	return m->dst_mode == 2 && m->dst[0] == 0xFF && m->dst[1] == 0xFF;
}

void trx24_air_begin(trx24_t *t, air_frame_t *f)
{
	int me = t->chip->index;
	air_rx_t *r = &f->rx[me];
	int audible = !r->lost && r->rssi_dbm >= AIR_SENSITIVITY_DBM;
	if (t->rx_serial && f->ch == channel(t) && audible) {
		/* locked on another frame: both are lost here */
		r->reason = AIR_RX_COLLISION;
		air_frame_t *g = air_frame_by_serial(t->rx_serial);
		if (g)
			g->rx[me].collided = 1;
		return;
	}
	if (!listening(t) || t->rx_serial) {
		r->reason = AIR_RX_STATE;
		return;
	}
	if (f->ch != channel(t)) {
		r->reason = AIR_RX_CHANNEL;
		return;
	}
	if (r->lost) {
		r->reason = AIR_RX_LOSS;
		return;
	}
	if (r->rssi_dbm < AIR_SENSITIVITY_DBM) {
		r->reason = AIR_RX_WEAK;
		return;
	}
	if (air_interferer(f, me, f->t0, f->t0 + 1)) {
		r->reason = AIR_RX_COLLISION;
		return;
	}
	if (air_jammed(f->ch, f->t0, f->t_end)) {
		r->reason = AIR_RX_JAM;
		return;
	}
	r->locked = 1;
	t->rx_serial = f->serial;
	/* RX_START after the PHR */
	timer_at(t, f->t0 + AIR_PHR_END_CYC, tm_rx);
}

/* rx timer phases: kept in rx_phase via the frame times */
static avr_cycle_count_t tm_rx(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	trx24_t *t = param;
	air_frame_t *f = air_frame_by_serial(t->rx_serial);
	if (!f)
		return 0;
	int me = t->chip->index;
	if (when < f->t0 + AIR_PHR_END_CYC + 1 && when >= f->t0 + AIR_PHR_END_CYC) {
		/* the PHR is in */
		if (t->state == ST_BUSY_TX_ARET) {
			t->rx_for_ack = 2;
			return 0;
		}
		REG(t, TST_RX_LENGTH_ADDR) = (uint8_t)f->len;
		set_state(t, t->state == ST_RX_AACK_ON ? ST_BUSY_RX_AACK : ST_BUSY_RX);
		irq(t, IRQ_RX_START);
		mhr_t m;
		parse_mhr(f->rx[me].data, f->len, &m);
		if (m.len >= 0 && filter_pass(t, &m) && m.len <= f->len)
			return f->t0 + AIR_PHR_END_CYC + (uint64_t)m.len * AIR_PSDU_OCTET_CYC(f->rate);
		return 0;
	}
	/* the MAC header is in and passed the filter */
	irq(t, IRQ_AMI);
	return 0;
}

static void write_rx_buffer(trx24_t *t, const air_frame_t *f, const uint8_t *data, int ok)
{
	memcpy(&REG(t, TRXFBST_ADDR), data, (size_t)f->len);
	if (f->len < 128)
		REG(t, TRXFBST_ADDR + f->len) = ok ? 255 : 64;     /* LQI */
	REG(t, TST_RX_LENGTH_ADDR) = (uint8_t)f->len;
	int ed = ifloor(f->rx[t->chip->index].rssi_dbm - RSSI_BASE_DBM);
	REG(t, PHY_ED_LEVEL_ADDR) = (uint8_t)(ed < 0 ? 0 : ed > 84 ? 84 : ed);
}

static void send_ack(trx24_t *t, const mhr_t *m, const uint8_t *data, uint64_t end)
{
	uint8_t *a = t->ack_psdu;
	int pd = (REG(t, CSMA_SEED_1_ADDR) & 0x20) && m->type == 3 && m->len < 127 &&
			data[m->len] == 0x04;      /* MAC command "data request" */
	a[0] = (uint8_t)(0x02 | (pd ? 0x10 : 0));
	a[1] = 0x00;
	a[2] = data[2];
	uint16_t fcs = trx24_crc16(a, 3);
	a[3] = (uint8_t)fcs;
	a[4] = (uint8_t)(fcs >> 8);
	uint64_t gap = (REG(t, XAH_CTRL_1_ADDR) & 0x04) ? 2 * SYM : T_TURNAROUND;
	t->ack_pending = 1;
	send_now(t, end + gap, a, 5);
	t->tx_phase = TXP_ACK_FRAME;
	timer_at(t, t->tx_end_cyc, tm_tx);
}

void trx24_air_end(trx24_t *t, air_frame_t *f)
{
	int me = t->chip->index;
	air_rx_t *r = &f->rx[me];
	if (!r->locked || t->rx_serial != f->serial) {
		if (r->locked && !r->reason)
			r->reason = AIR_RX_STATE;     /* the radio left the reception */
		return;
	}
	t->rx_serial = 0;
	cancel(t, tm_rx);
	uint8_t data[AIR_PSDU_MAX];
	memcpy(data, r->data, (size_t)f->len);
	/* a PSDU at another rate than this radio's, or below that rate's
	 * sensitivity (air.h), is not demodulated: garbled like a collision */
	int undecodable = f->rate != data_rate(t) || r->rssi_dbm < air_rate_sensitivity_dbm[f->rate];
	if (r->collided || undecodable) {
		/* a second signal garbles the bits: one byte XORed is enough for the
		 * FCS (CRC-16 detects every burst up to 16 bits) */
		int k = (int)(air_uniform(f->t0, (uint64_t)me, 7) * f->len);
		data[k < f->len ? k : 0] ^= (uint8_t)(1 + (int)(air_uniform(f->t0, me, 8) * 255));
	}
	int fcs_ok = f->len >= 2 && trx24_crc16(data, f->len) == 0;
	r->reason = r->collided ? AIR_RX_COLLISION : fcs_ok ? AIR_RX_OK : AIR_RX_CRC;
	uint64_t end = f->t_end;
	REG(t, PHY_RSSI_ADDR) = (uint8_t)((REG(t, PHY_RSSI_ADDR) & 0x7F) | (fcs_ok ? 0x80 : 0));

	if (t->state == ST_BUSY_TX_ARET) {
		/* TX_ARET waiting for its ACK */
		int was_timely = t->rx_for_ack == 2;
		t->rx_for_ack = 1;
		mhr_t m;
		parse_mhr(data, f->len, &m);
		if (was_timely && fcs_ok && f->len == 5 && (data[0] & 7) == 2 &&
				data[2] == t->aret_seq) {
			aret_finish(t, (data[0] & 0x10) ? TRAC_SUCCESS_DATA_PENDING : TRAC_SUCCESS, end);
			return;
		}
		if (end >= t->ack_deadline) {
			t->rx_for_ack = 0;
			aret_no_ack(t, end);
		}
		return;
	}
	if (t->state == ST_BUSY_RX) {
		write_rx_buffer(t, f, data, fcs_ok);
		irq(t, IRQ_RX_END);
		settle(t, ST_RX_ON, end);
		return;
	}
	if (t->state == ST_BUSY_RX_AACK) {
		mhr_t m;
		parse_mhr(data, f->len, &m);
		int prom = REG(t, XAH_CTRL_1_ADDR) & 0x02;
		if (prom) {
			write_rx_buffer(t, f, data, fcs_ok);
			t->trac = TRAC_SUCCESS;
			irq(t, IRQ_RX_END);
			settle(t, ST_RX_AACK_ON, end);
			return;
		}
		if (fcs_ok && filter_pass(t, &m)) {
			write_rx_buffer(t, f, data, 1);
			t->trac = TRAC_SUCCESS;
			irq(t, IRQ_RX_END);
			if (m.ack_req && !is_broadcast(&m) && !(REG(t, CSMA_SEED_1_ADDR) & 0x10) &&
					(m.type == 1 || m.type == 3)) {
				send_ack(t, &m, data, end);
				return;
			}
		}
		settle(t, ST_RX_AACK_ON, end);
		return;
	}
}

/* ------------------------------------------------------- CCA and ED --- */

static avr_cycle_count_t tm_cca(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	trx24_t *t = param;
	int idle = cca_idle(t, when - T_CCA, when);
	if (!t->ed_running) {
		t->cca_done = 1;
		t->cca_status = (uint8_t)idle;
	}
	t->ed_running = 0;
	irq(t, IRQ_CCA_ED_DONE);
	return 0;
}

/* ------------------------------------------------------------ commands --- */

static int is_on_state(uint8_t s)
{
	return s == ST_PLL_ON || s == ST_RX_ON || s == ST_RX_AACK_ON || s == ST_TX_ARET_ON;
}

static uint8_t cmd_target(uint8_t cmd)
{
	switch (cmd) {
	case CMD_RX_ON: return ST_RX_ON;
	case CMD_TRX_OFF: return ST_TRX_OFF;
	case CMD_PLL_ON: return ST_PLL_ON;
	case CMD_RX_AACK_ON: return ST_RX_AACK_ON;
	case CMD_TX_ARET_ON: return ST_TX_ARET_ON;
	default: return 0;
	}
}

static void command(trx24_t *t, uint8_t cmd, uint64_t now)
{
	uint8_t s = t->state;
	if (cmd == CMD_NOP)
		return;
	if (s == ST_SLEEP || s == ST_P_ON)
		return;             /* only SLPTR / TRXRST leave these */
	if (cmd == CMD_FORCE_TRX_OFF) {
		if (s == ST_TRX_OFF)
			return;
		abort_all(t);
		cancel(t, tm_state);
		transition(t, ST_TRX_OFF, T_ON_TO_ON, now);
		return;
	}
	if (cmd == CMD_FORCE_PLL_ON) {
		if (s == ST_TRX_OFF || (s == ST_TRANSITION && is_off_state(t->target)))
			return;         /* not valid from TRX_OFF or SLEEP */
		abort_all(t);
		cancel(t, tm_state);
		transition(t, ST_PLL_ON, T_ON_TO_ON, now);
		return;
	}
	/* BUSY_RX_AACK: "If the radio transceiver is within a frame receive or
	 * acknowledgment procedure (BUSY_RX_AACK) the state change is executed
	 * after finishing" (datasheet 9.4.2.2, State Control; only FORCE_TRX_OFF
	 * and FORCE_PLL_ON cancel the transaction): the frame, its RX_END and its
	 * ACK complete first. Basic BUSY_RX: PLL_ON aborts the reception (the
	 * datasheet names no delay there; see below). */
	if (s == ST_TRANSITION || s == ST_BUSY_TX || s == ST_BUSY_TX_ARET || s == ST_BUSY_RX_AACK ||
			(s == ST_BUSY_RX && cmd != CMD_PLL_ON)) {
		if (cmd != CMD_TX_START)
			t->pending_cmd = cmd;
		return;
	}
	if (cmd == CMD_TX_START) {
		if (s == ST_PLL_ON)
			start_basic_tx(t, now);
		else if (s == ST_TX_ARET_ON)
			start_aret(t, now);
		return;
	}
	uint8_t target = cmd_target(cmd);
	if (!target || target == s)
		return;
	if (s == ST_BUSY_RX) {
		/* PLL_ON aborts a basic-mode reception */
		abort_rx(t);
		transition(t, ST_PLL_ON, T_ON_TO_ON, now);
		return;
	}
	if (s == ST_TRX_OFF) {
		transition(t, target, T_OFF_TO_ON, now);
		t->trans_irq = IRQ_PLL_LOCK;
		return;
	}
	if (is_on_state(s))
		transition(t, target, T_ON_TO_ON, now);
}

/* ----------------------------------------------------------------- AES --- */

static const uint8_t sbox[256] = {
	0x63,0x7c,0x77,0x7b,0xf2,0x6b,0x6f,0xc5,0x30,0x01,0x67,0x2b,0xfe,0xd7,0xab,0x76,
	0xca,0x82,0xc9,0x7d,0xfa,0x59,0x47,0xf0,0xad,0xd4,0xa2,0xaf,0x9c,0xa4,0x72,0xc0,
	0xb7,0xfd,0x93,0x26,0x36,0x3f,0xf7,0xcc,0x34,0xa5,0xe5,0xf1,0x71,0xd8,0x31,0x15,
	0x04,0xc7,0x23,0xc3,0x18,0x96,0x05,0x9a,0x07,0x12,0x80,0xe2,0xeb,0x27,0xb2,0x75,
	0x09,0x83,0x2c,0x1a,0x1b,0x6e,0x5a,0xa0,0x52,0x3b,0xd6,0xb3,0x29,0xe3,0x2f,0x84,
	0x53,0xd1,0x00,0xed,0x20,0xfc,0xb1,0x5b,0x6a,0xcb,0xbe,0x39,0x4a,0x4c,0x58,0xcf,
	0xd0,0xef,0xaa,0xfb,0x43,0x4d,0x33,0x85,0x45,0xf9,0x02,0x7f,0x50,0x3c,0x9f,0xa8,
	0x51,0xa3,0x40,0x8f,0x92,0x9d,0x38,0xf5,0xbc,0xb6,0xda,0x21,0x10,0xff,0xf3,0xd2,
	0xcd,0x0c,0x13,0xec,0x5f,0x97,0x44,0x17,0xc4,0xa7,0x7e,0x3d,0x64,0x5d,0x19,0x73,
	0x60,0x81,0x4f,0xdc,0x22,0x2a,0x90,0x88,0x46,0xee,0xb8,0x14,0xde,0x5e,0x0b,0xdb,
	0xe0,0x32,0x3a,0x0a,0x49,0x06,0x24,0x5c,0xc2,0xd3,0xac,0x62,0x91,0x95,0xe4,0x79,
	0xe7,0xc8,0x37,0x6d,0x8d,0xd5,0x4e,0xa9,0x6c,0x56,0xf4,0xea,0x65,0x7a,0xae,0x08,
	0xba,0x78,0x25,0x2e,0x1c,0xa6,0xb4,0xc6,0xe8,0xdd,0x74,0x1f,0x4b,0xbd,0x8b,0x8a,
	0x70,0x3e,0xb5,0x66,0x48,0x03,0xf6,0x0e,0x61,0x35,0x57,0xb9,0x86,0xc1,0x1d,0x9e,
	0xe1,0xf8,0x98,0x11,0x69,0xd9,0x8e,0x94,0x9b,0x1e,0x87,0xe9,0xce,0x55,0x28,0xdf,
	0x8c,0xa1,0x89,0x0d,0xbf,0xe6,0x42,0x68,0x41,0x99,0x2d,0x0f,0xb0,0x54,0xbb,0x16,
};
static uint8_t inv_sbox[256];

static uint8_t xtime(uint8_t x) { return (uint8_t)((x << 1) ^ ((x & 0x80) ? 0x1B : 0)); }
static uint8_t gmul(uint8_t a, uint8_t b)
{
	uint8_t r = 0;
	while (b) {
		if (b & 1)
			r ^= a;
		a = xtime(a);
		b >>= 1;
	}
	return r;
}

/* FIPS-197 5.2: the 11 round keys of AES-128 */
static void expand_key(const uint8_t key[16], uint8_t rk[11][16])
{
	static const uint8_t rcon[10] = { 1, 2, 4, 8, 16, 32, 64, 128, 0x1B, 0x36 };
	memcpy(rk[0], key, 16);
	for (int r = 1; r <= 10; r++) {
		const uint8_t *p = rk[r - 1];
		uint8_t tmp[4] = { sbox[p[13]], sbox[p[14]], sbox[p[15]], sbox[p[12]] };
		tmp[0] ^= rcon[r - 1];
		for (int i = 0; i < 4; i++)
			rk[r][i] = p[i] ^ tmp[i];
		for (int i = 4; i < 16; i++)
			rk[r][i] = p[i] ^ rk[r][i - 4];
	}
}

/* the key schedule run backwards from the last round key */
static void expand_key_from_last(const uint8_t last[16], uint8_t rk[11][16])
{
	static const uint8_t rcon[10] = { 1, 2, 4, 8, 16, 32, 64, 128, 0x1B, 0x36 };
	memcpy(rk[10], last, 16);
	for (int r = 10; r >= 1; r--) {
		const uint8_t *n = rk[r];
		uint8_t *p = rk[r - 1];
		for (int i = 15; i >= 4; i--)
			p[i] = n[i] ^ n[i - 4];
		uint8_t tmp[4] = { sbox[p[13]], sbox[p[14]], sbox[p[15]], sbox[p[12]] };
		tmp[0] ^= rcon[r - 1];
		for (int i = 0; i < 4; i++)
			p[i] = n[i] ^ tmp[i];
	}
}

static void sub_shift(uint8_t s[16], const uint8_t *box, int inverse)
{
	uint8_t o[16];
	for (int c = 0; c < 4; c++)
		for (int r = 0; r < 4; r++) {
			int from = inverse ? ((c - r + 4) % 4) : ((c + r) % 4);
			o[4 * c + r] = box[s[4 * from + r]];
		}
	memcpy(s, o, 16);
}

static void mix_columns(uint8_t s[16], int inverse)
{
	for (int c = 0; c < 4; c++) {
		uint8_t *a = s + 4 * c, b[4];
		for (int r = 0; r < 4; r++) {
			if (!inverse)
				b[r] = (uint8_t)(gmul(a[r], 2) ^ gmul(a[(r + 1) % 4], 3) ^ a[(r + 2) % 4] ^
						a[(r + 3) % 4]);
			else
				b[r] = (uint8_t)(gmul(a[r], 14) ^ gmul(a[(r + 1) % 4], 11) ^
						gmul(a[(r + 2) % 4], 13) ^ gmul(a[(r + 3) % 4], 9));
		}
		memcpy(a, b, 4);
	}
}

static void add_key(uint8_t s[16], const uint8_t k[16])
{
	for (int i = 0; i < 16; i++)
		s[i] ^= k[i];
}

static void aes_encrypt(uint8_t s[16], uint8_t rk[11][16])
{
	add_key(s, rk[0]);
	for (int r = 1; r <= 10; r++) {
		sub_shift(s, sbox, 0);
		if (r < 10)
			mix_columns(s, 0);
		add_key(s, rk[r]);
	}
}

static void aes_decrypt(uint8_t s[16], uint8_t rk[11][16])
{
	add_key(s, rk[10]);
	for (int r = 9; r >= 0; r--) {
		sub_shift(s, inv_sbox, 1);
		add_key(s, rk[r]);
		if (r > 0)
			mix_columns(s, 1);
	}
}

static void aes_start(trx24_t *t, uint64_t now)
{
	uint8_t rk[11][16];
	int decrypt = t->aes_ctrl & 0x08, cbc = t->aes_ctrl & 0x20;
	if (cbc && !decrypt)
		add_key(t->aes_state, t->aes_chain);
	if (!decrypt) {
		expand_key(t->aes_key, rk);
		aes_encrypt(t->aes_state, rk);
		memcpy(t->aes_key_out, rk[10], 16);
	} else {
		expand_key_from_last(t->aes_key, rk);
		aes_decrypt(t->aes_state, rk);
		if (cbc)
			add_key(t->aes_state, t->aes_chain);
		memcpy(t->aes_key_out, rk[0], 16);
	}
	memcpy(t->aes_chain, t->aes_state, 16);
	t->aes_busy = 1;
	t->aes_status = 0;
	timer_at(t, now + T_AES, tm_aes);
}

static avr_cycle_count_t tm_aes(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr; (void)when;
	trx24_t *t = param;
	t->aes_busy = 0;
	t->aes_ki = t->aes_si = 0;
	t->aes_status |= 0x01;
	if (t->aes_ctrl & 0x04)
		avr_raise_interrupt(t->chip->avr, &t->aes_vec);
	return 0;
}

/* ------------------------------------------------------ register access --- */

static int read_only(uint16_t addr)
{
	return addr >= PART_NUM_ADDR && addr <= MAN_ID_1_ADDR;
}

static void mirror_masks(trx24_t *t)
{
	/* simavr tests a vector's enable bit in avr->data: keep copies there */
	avr_t *avr = t->chip->avr;
	avr->data[IRQ_MASK_ADDR] = REG(t, IRQ_MASK_ADDR);
	avr->data[AES_CTRL_ADDR] = t->aes_ctrl;
}

void trx24_reset(trx24_t *t)
{
	avr_t *avr = t->chip->avr;
	if (avr) {
		abort_all(t);
		cancel(t, tm_state);
		cancel(t, tm_aes);
		for (int i = 0; i < TRX24_NIRQ; i++)
			avr_clear_interrupt(avr, &t->vec[i]);
		avr_clear_interrupt(avr, &t->aes_vec);
	}
	memset(t->reg, 0, sizeof t->reg);
	REG(t, TRX_CTRL_1_ADDR) = TRX_CTRL_1_RESET;
	REG(t, PHY_TX_PWR_ADDR) = PHY_TX_PWR_RESET;
	REG(t, PHY_ED_LEVEL_ADDR) = 0xFF;
	REG(t, PHY_CC_CCA_ADDR) = PHY_CC_CCA_RESET;
	REG(t, CCA_THRES_ADDR) = CCA_THRES_RESET;
	REG(t, SFD_VALUE_ADDR) = SFD_VALUE_RESET;
	REG(t, PART_NUM_ADDR) = TRX24_PART_NUM_VALUE;
	REG(t, VERSION_NUM_ADDR) = TRX24_VERSION_NUM_VALUE;
	REG(t, MAN_ID_0_ADDR) = TRX24_MAN_ID_0_VALUE;
	REG(t, MAN_ID_1_ADDR) = TRX24_MAN_ID_1_VALUE;
	REG(t, SHORT_ADDR_0_ADDR) = ADDR_UNSET;
	REG(t, SHORT_ADDR_1_ADDR) = ADDR_UNSET;
	REG(t, PAN_ID_0_ADDR) = ADDR_UNSET;
	REG(t, PAN_ID_1_ADDR) = ADDR_UNSET;
	REG(t, XAH_CTRL_0_ADDR) = XAH_CTRL_0_RESET;
	REG(t, CSMA_SEED_1_ADDR) = CSMA_SEED_1_RESET;
	REG(t, CSMA_BE_ADDR) = CSMA_BE_RESET;
	t->slptr = 0;
	t->trac = 0;
	t->cca_done = t->cca_status = 0;
	t->aes_ctrl = t->aes_status = 0;
	t->aes_busy = 0;
	t->aes_ki = t->aes_si = 0;
	memset(t->aes_chain, 0, 16);
	reseed(t);
	t->noise = 0x5EED0000ull + (uint64_t)(t->chip ? t->chip->index : 0);
	if (avr) {
		mirror_masks(t);
		/* RESET -> TRX_OFF */
		t->target = ST_TRX_OFF;
		set_state(t, ST_TRANSITION);
		t->trans_irq = IRQ_AWAKE;
		timer_at(t, avr->cycle + T_RESET_TO_OFF, tm_state);
	} else {
		t->state = ST_TRX_OFF;
	}
}

void trx24_power_off(trx24_t *t)
{
	abort_all(t);
	cancel(t, tm_state);
	cancel(t, tm_aes);
	t->state = ST_P_ON;
	update_on(t);
}

static uint8_t trx24_read(void *ctx, uint16_t addr)
{
	trx24_t *t = ctx;
	t->reads++;
	uint64_t now = now_of(t);
	switch (addr) {
	case TRXPR_ADDR:
		return (uint8_t)(t->slptr ? 0x02 : 0);
	case TRX_STATUS_ADDR:
		return (uint8_t)(t->cca_done << 7 | t->cca_status << 6 | t->state);
	case TRX_STATE_ADDR:
		return (uint8_t)(t->trac << 5 | (REG(t, TRX_STATE_ADDR) & 0x1F));
	case PHY_RSSI_ADDR: {
		double p = air_energy_dbm(t->chip->index, channel(t), now > 32 ? now - 32 : 0, now + 1,
				NULL);
		int rssi = p < RSSI_BASE_DBM ? 0 : (int)((p - RSSI_BASE_DBM) / 3.0) + 1;
		if (rssi > 28)
			rssi = 28;
		if (!(t->state == ST_RX_ON || t->state == ST_BUSY_RX || t->state == ST_RX_AACK_ON ||
				t->state == ST_BUSY_RX_AACK))
			rssi = 0;
		t->noise = t->noise * 6364136223846793005ull + 1442695040888963407ull;
		uint8_t rnd = (uint8_t)((t->noise >> 61) & 3);
		return (uint8_t)((REG(t, PHY_RSSI_ADDR) & 0x80) | rnd << 5 | rssi);
	}
	case IRQ_STATUS_ADDR:
		return REG(t, IRQ_STATUS_ADDR);
	case AES_CTRL_ADDR:
		t->aes_ki = t->aes_si = 0;     /* re-initialises the buffer pointers */
		return (uint8_t)(t->aes_ctrl & 0x7F);
	case AES_STATUS_ADDR:
		return t->aes_status;
	case AES_STATE_ADDR:
		if (t->aes_busy) {
			t->aes_status |= 0x80;
			return 0;
		}
		return t->aes_state[t->aes_si++ & 15];
	case AES_KEY_ADDR:
		if (t->aes_busy) {
			t->aes_status |= 0x80;
			return 0;
		}
		return t->aes_key_out[t->aes_ki++ & 15];
	default:
		return t->reg[R(addr)];
	}
}

static void trx24_write(void *ctx, uint16_t addr, uint8_t v)
{
	trx24_t *t = ctx;
	t->writes++;
	uint64_t now = now_of(t);
	if (read_only(addr))
		return;
	switch (addr) {
	case TRXPR_ADDR: {
		if (v & 0x01) {               /* TRXRST */
			trx24_reset(t);
			return;
		}
		int rise = (v & 0x02) && !t->slptr, fall = !(v & 0x02) && t->slptr;
		t->slptr = (v & 0x02) != 0;
		if (rise) {
			if (t->state == ST_TRX_OFF) {
				set_state(t, ST_SLEEP);
			} else if (t->state == ST_PLL_ON || t->state == ST_TX_ARET_ON) {
				command(t, CMD_TX_START, now);
			}
		} else if (fall && t->state == ST_SLEEP) {
			t->target = ST_TRX_OFF;
			set_state(t, ST_TRANSITION);
			t->trans_irq = IRQ_AWAKE;
			timer_at(t, now + T_SLEEP_TO_OFF, tm_state);
		}
		return;
	}
	case TRX_STATUS_ADDR:
		return;
	case TRX_STATE_ADDR:
		REG(t, TRX_STATE_ADDR) = v & 0x1F;
		command(t, v & 0x1F, now);
		return;
	case IRQ_MASK_ADDR: {
		uint8_t old = REG(t, IRQ_MASK_ADDR);
		REG(t, IRQ_MASK_ADDR) = v;
		mirror_masks(t);
		for (int i = 0; i < TRX24_NIRQ; i++) {
			uint8_t m = (uint8_t)(1u << i);
			if ((v & m) && !(old & m) && (REG(t, IRQ_STATUS_ADDR) & m))
				avr_raise_interrupt(t->chip->avr, &t->vec[i]);
			if (!(v & m))
				avr_clear_interrupt(t->chip->avr, &t->vec[i]);
		}
		return;
	}
	case IRQ_STATUS_ADDR:
		for (int i = 0; i < TRX24_NIRQ; i++)
			if (v & (1u << i)) {
				REG(t, IRQ_STATUS_ADDR) &= (uint8_t)~(1u << i);
				avr_clear_interrupt(t->chip->avr, &t->vec[i]);
			}
		return;
	case PHY_CC_CCA_ADDR:
		REG(t, PHY_CC_CCA_ADDR) = v & 0x7F;
		if ((v & 0x80) && (t->state == ST_RX_ON || t->state == ST_BUSY_RX)) {
			t->cca_done = 0;
			t->cca_status = 0;
			t->ed_running = 0;
			timer_at(t, now + T_CCA, tm_cca);
		}
		return;
	case PHY_ED_LEVEL_ADDR:
		if (t->state == ST_RX_ON || t->state == ST_BUSY_RX) {
			t->ed_running = 1;
			timer_at(t, now + T_CCA, tm_cca);
		}
		return;
	case PHY_RSSI_ADDR:
		return;
	case CSMA_SEED_0_ADDR:
	case CSMA_SEED_1_ADDR:
		t->reg[R(addr)] = v;
		reseed(t);
		return;
	case AES_CTRL_ADDR:
		t->aes_ctrl = (uint8_t)(v & 0x2C);
		mirror_masks(t);
		if (v & 0x80) {
			if (t->aes_busy)
				t->aes_status |= 0x80;
			else
				aes_start(t, now);
		}
		if (!(v & 0x04))
			avr_clear_interrupt(t->chip->avr, &t->aes_vec);
		return;
	case AES_STATUS_ADDR:
		return;
	case AES_STATE_ADDR:
		if (t->aes_busy) {
			t->aes_status |= 0x80;
			return;
		}
		t->aes_state[t->aes_si++ & 15] = v;
		return;
	case AES_KEY_ADDR:
		if (t->aes_busy) {
			t->aes_status |= 0x80;
			return;
		}
		t->aes_key[t->aes_ki++ & 15] = v;
		return;
	case TRX_CTRL_2_ADDR:
		t->reg[R(addr)] = v & TRX_CTRL_2_WRITABLE;    /* bits 6:2 reserved, read 0 */
		return;
	default:
		t->reg[R(addr)] = v;
	}
}

void trx24_attach(chip_t *c)
{
	trx24_t *t = calloc(1, sizeof *t);
	t->chip = c;
	if (!inv_sbox[0x63] && !inv_sbox[0]) {
		for (int i = 0; i < 256; i++)
			inv_sbox[sbox[i]] = (uint8_t)i;
	}
	avr_t *avr = c->avr;
	for (int i = 0; i < TRX24_NIRQ; i++) {
		t->vec[i].vector = (uint8_t)(VECTOR_PLL_LOCK + i);
		t->vec[i].enable = (avr_regbit_t)AVR_IO_REGBIT(IRQ_MASK_ADDR, i);
		avr_register_vector(avr, &t->vec[i]);
		avr_irq_register_notify(&t->vec[i].irq[AVR_INT_IRQ_RUNNING], vector_running, t);
	}
	t->aes_vec.vector = VECTOR_AES_READY;
	t->aes_vec.enable = (avr_regbit_t)AVR_IO_REGBIT(AES_CTRL_ADDR, 2);
	avr_register_vector(avr, &t->aes_vec);
	c->trx = t;
	c->xio = (xio_handler_t){ .lo = TRX24_ADDR_LO, .hi = TRX24_ADDR_HI,
			.read = trx24_read, .write = trx24_write, .ctx = t };
	trx24_reset(t);
}

void trx24_detach(chip_t *c)
{
	trx24_t *t = c->trx;
	if (t && t->radio_on)
		air_radio_on(0);
	free(c->trx);
	c->trx = NULL;
	memset(&c->xio, 0, sizeof c->xio);
}
