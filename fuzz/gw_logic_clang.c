/*
 * gw_logic_clang.c - gateway/gw_logic.c, unmodified, for clang: its
 * _Static_asserts fold float arithmetic (GW_GAP_TOLERANCE_M x 100) into an
 * integer constant, which gcc accepts and clang refuses. The assertions are
 * checked by every gcc build of the same file (avr-gcc, `make -C firmware
 * host`); here they become empty declarations.
 */
#define _Static_assert(cond, msg) struct fuzz_static_assert_checked_by_gcc
#include "gw_logic.c"
