"""The project's CAN database and its E2E protection (AUTOSAR profile 2, as
cantools implements it), for everything in the harness that builds or checks
frames: the plant's sensor and ESC, the tests, the inspection."""
from __future__ import annotations

import functools
import re

import cantools
from cantools.autosar.end_to_end import check_profile2_crc, compute_profile2_crc

from . import paths

DBC_PATH = paths.ROOT / "dbc" / "trigger_chain.dbc"
E2E_ATTRIBUTE = "E2EDataIDs"
E2E_COUNTER_MODULO = 16        # profile 2: a 4-bit counter in the low nibble of byte 1
#: AUTOSAR E2E_P02Protect increments its counter (initially 0) before it writes it, so a
#: stream's first frame carries 1 (firmware/common/e2e.h, E2E_P02_FIRST_COUNTER)
E2E_FIRST_COUNTER = 1


@functools.lru_cache(maxsize=None)
def database(path: str = str(DBC_PATH)) -> cantools.database.Database:
    return cantools.database.load_file(path, strict=True)


def message(name: str):
    return database().get_message_by_name(name)


def data_ids(msg) -> list[int] | None:
    """The message's profile-2 DataIDList (16 entries) from the DBC, or None."""
    attrs = getattr(msg.dbc, "attributes", None) or {}
    attr = attrs.get(E2E_ATTRIBUTE)
    if attr is None:
        return None
    ids = [int(x, 0) for x in re.findall(r"0[xX][0-9a-fA-F]+|\d+", str(attr.value))]
    if len(ids) != E2E_COUNTER_MODULO:
        raise ValueError(f"{msg.name}: {E2E_ATTRIBUTE} must list 16 data ids, has {len(ids)}")
    return ids


def _prefix(msg) -> str:
    return msg.signals[0].name.split("_")[0]


def encode(msg, counter: int | None = None, **signals) -> bytes:
    """Encode with cantools; E2E-protected messages get their counter and CRC.
    Signals not given take their minimum (or 0)."""
    values = {s.name: (s.minimum if s.minimum is not None else 0) for s in msg.signals}
    values.update(signals)
    ids = data_ids(msg)
    if ids is not None:
        c = (counter or 0) % E2E_COUNTER_MODULO
        values[f"{_prefix(msg)}_CRC"] = 0
        values[f"{_prefix(msg)}_AliveCounter"] = c
    data = bytearray(msg.encode(values, strict=False))
    if ids is not None:
        data[0] = compute_profile2_crc(bytes(data), ids[data[1] & 0x0F])
    return bytes(data)


def e2e_ok(msg, data: bytes) -> bool:
    ids = data_ids(msg)
    return ids is not None and len(data) >= 2 and bool(check_profile2_crc(bytes(data), ids[data[1] & 0x0F]))
