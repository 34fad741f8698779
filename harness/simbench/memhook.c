/*
 * memhook.c - data-space accesses above simavr's I/O callback table.
 *
 * simavr dispatches register callbacks only for data addresses below
 * 32 + MAX_IOs (0x137 with Debian's 1.6 build, MAX_IOs = 280), and
 * avr_register_io_write() aborts for anything above. The ATmega128RFA1 keeps
 * its transceiver (TRX24) registers and frame buffer at 0x139-0x1FF, above that
 * table. Every other data access of the core goes through
 * avr_core_watch_write()/avr_core_watch_read(), which libsimavr.so calls through
 * its PLT; the bench executable defines both, the dynamic linker binds the
 * library's calls to them, and they hand the extended range to the chip's
 * xio handler (trx24.c). memhook_selftest() proves at start-up, by executing
 * real STS/LDS instructions on a scratch ATmega128RFA1, that the binding is
 * live: the bench refuses to run with a dead radio.
 *
 * Both functions do what simavr 1.6's own do: wrap addresses past RAMEND with
 * a warning, honour gdb watchpoints (in the handler's range as well: simavr's
 * would not see those accesses at all), and outside the handler's range store
 * to/load from avr->data. gdb.c reports the I/O registers' accesses.
 */
#include <stdlib.h>
#include <string.h>
#include "bench.h"
#include <simavr/sim_gdb.h>
#include <simavr/sim_core.h>
#include "trx24.h"
#include "gdb.h"

int memhook_disabled_for_test;
static unsigned long hook_writes, hook_reads;

/* The full paths: an address past RAMEND wraps with a warning, gdb's
 * watchpoints are honoured. */
static void __attribute__((noinline, cold)) watch_write_slow(avr_t *avr, uint16_t addr, uint8_t v)
{
	if (addr > avr->ramend) {
		AVR_LOG(avr, LOG_WARNING,
				"CORE: *** Wrapping write address PC=%04x v=%02x Address %04x --> %04x\n",
				avr->pc, v, addr, addr % (avr->ramend + 1));
		addr = addr % (avr->ramend + 1);
	}
	/* before the handler: a watchpoint on a TRX24 register is reported too */
	if (avr->gdb)
		avr_gdb_handle_watchpoints(avr, addr, GDB_ACCESS_WRITE);
	chip_t *c = chip_of(avr);
	if (c && c->xio.write && addr >= c->xio.lo && addr <= c->xio.hi && !memhook_disabled_for_test) {
		hook_writes++;
		c->xio.write(c->xio.ctx, addr, v);
		return;
	}
	avr->data[addr] = v;
}

static uint8_t __attribute__((noinline, cold)) watch_read_slow(avr_t *avr, uint16_t addr)
{
	if (addr > avr->ramend) {
		AVR_LOG(avr, LOG_WARNING,
				"CORE: *** Wrapping read address PC=%04x Address %04x --> %04x\n",
				avr->pc, addr, addr % (avr->ramend + 1));
		addr = addr % (avr->ramend + 1);
	}
	if (avr->gdb)
		avr_gdb_handle_watchpoints(avr, addr, GDB_ACCESS_READ);
	chip_t *c = chip_of(avr);
	if (c && c->xio.read && addr >= c->xio.lo && addr <= c->xio.hi && !memhook_disabled_for_test) {
		hook_reads++;
		return c->xio.read(c->xio.ctx, addr);
	}
	return avr->data[addr];
}

/* Every SRAM load and store of every chip comes here: the common case (in
 * range, no gdb) is kept a leaf without a stack frame; it does what the slow
 * path does for it. */
void avr_core_watch_write(avr_t *avr, uint16_t addr, uint8_t v)
{
	if (__builtin_expect(addr > avr->ramend || avr->gdb, 0)) {
		watch_write_slow(avr, addr, v);
		return;
	}
	chip_t *c = chip_of(avr);
	if (c && addr >= c->xio.lo && addr <= c->xio.hi && c->xio.write && !memhook_disabled_for_test) {
		hook_writes++;
		c->xio.write(c->xio.ctx, addr, v);
		return;
	}
	avr->data[addr] = v;
}

uint8_t avr_core_watch_read(avr_t *avr, uint16_t addr)
{
	if (__builtin_expect(addr > avr->ramend || avr->gdb, 0))
		return watch_read_slow(avr, addr);
	chip_t *c = chip_of(avr);
	if (c && addr >= c->xio.lo && addr <= c->xio.hi && c->xio.read && !memhook_disabled_for_test) {
		hook_reads++;
		return c->xio.read(c->xio.ctx, addr);
	}
	return avr->data[addr];
}

/*
 * Probe program, hand-assembled (AVR instruction set manual):
 *   ldi r24, 0xA5        ; 0xEA85
 *   sts SHORT_ADDR_0, r24 ; 0x9380 0x0160
 *   lds r25, SHORT_ADDR_0 ; 0x9190 0x0160
 *   lds r26, PART_NUM     ; 0x91A0 0x015C
 *   rjmp .-2              ; 0xCFFF
 * With the hook live, the write reaches the TRX24 model (and not avr->data),
 * r25 reads it back from the model and r26 holds the model's PART_NUM (0x83).
 */
int memhook_selftest(bench_t *b, char *why, size_t why_len)
{
	static const uint8_t probe[] = {
		0x85, 0xEA,
		0x80, 0x93, 0x60, 0x01,
		0x90, 0x91, 0x60, 0x01,
		0xA0, 0x91, 0x5C, 0x01,
		0xFF, 0xCF,
	};
	avr_t *avr = avr_make_mcu_by_name("atmega128rfa1");
	if (!avr) {
		snprintf(why, why_len, "simavr has no atmega128rfa1 core");
		return -1;
	}
	chip_t scratch;
	memset(&scratch, 0, sizeof scratch);
	snprintf(scratch.name, sizeof scratch.name, "selftest");
	scratch.bench = b;
	scratch.avr = avr;
	avr->custom.data = &scratch;
	avr_init(avr);
	avr->custom.data = &scratch;
	avr->frequency = BENCH_F_CPU_HZ;
	avr->log = LOG_NONE;
	trx24_attach(&scratch);
	avr_loadcode(avr, (uint8_t *)probe, sizeof probe, 0);
	avr->pc = 0;
	unsigned long w0 = hook_writes, r0 = hook_reads;
	for (int i = 0; i < 4; i++)
		avr->pc = avr_run_one(avr);
	uint8_t r25 = avr->data[25], r26 = avr->data[26];
	uint8_t ram = avr->data[SHORT_ADDR_0_ADDR];
	unsigned long dw = hook_writes - w0, dr = hook_reads - r0;
	trx24_detach(&scratch);
	avr->custom.data = NULL;
	avr_terminate(avr);
	free(avr);

	if (dw < 1 || dr < 2 || r25 != 0xA5 || r26 != TRX24_PART_NUM_VALUE || ram != 0) {
		snprintf(why, why_len,
				"TRX24 register interception is not live: libsimavr's data accesses do not "
				"reach the bench's avr_core_watch_write/read (hooked writes %lu, reads %lu, "
				"SHORT_ADDR_0 read back 0x%02x, PART_NUM read 0x%02x, plain RAM 0x%02x). "
				"The radio registers at 0x139-0x1FF would be dead RAM.",
				dw, dr, r25, r26, ram);
		b->trx_hook_live = 0;
		return -1;
	}
	b->trx_hook_live = 1;
	return 0;
}
