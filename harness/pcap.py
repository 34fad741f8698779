"""The bench's air as a pcap capture for Wireshark and tshark (docs/radio_protocol.md,
"Reading the air in Wireshark").

    python -m harness trace --seconds 1 --pcap air.pcap    # + air.wireshark/, the tables
    WIRESHARK_CONFIG_DIR=air.wireshark wireshark air.pcap   # run --report DIR: DIR/air.pcap, DIR/wireshark/

Every frame that went over the air (the bench's ``air frame`` event: the PSDU as sent,
FCS included) is one record of link type LINKTYPE_IEEE802_15_4_TAP (283; the TAP header
of the IEEE 802.15.4 TAP specification, github.com/jkcko/ieee802.15.4-tap), with TLVs:

* FCS type (0): 16-bit CRC;
* channel (3): the channel number, page 0;
* RSS (1), dBm, and LQI (10), as a sniffer beside the best receiver would see the frame
  (the bench's ``air rx`` events: the strongest intact reception, else the strongest
  damaged one, else the strongest): LQI is the bench radio's 255 for an intact frame
  and 64 for a damaged one (harness/simbench/trx24.c), 64 only when every radio that
  listened got it damaged (crc, collision, jam); a frame no radio heard gets the
  sender's TX power and 255;
* start and end of frame (5, 6), ns of virtual time.

The record's time is the frame's end (when a receiver has it), as ns since
``LOG_EPOCH_S`` + virtual time (the CAN logs' epoch: harness/buslog.py).

Wireshark needs two tables to check the MICs, written beside the capture by
``write_wireshark_config`` (a Wireshark configuration folder for ``-C`` / tshark's
``-o``): ``ieee802154_keys`` (the vehicle key, key index 0, no hash) and
``802154_addresses`` (short address and PAN -> EUI-64): the frames carry short
addresses only, and the CCM* nonce is built from the sender's EUI-64
(802.15.4-2006 7.6.3.2). Both come from the vehicle record in the images' EEPROM
(firmware/common/vehicle_cfg.h): the PAN, the EUI base and the key.
"""
from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

from . import paths
from .bench import Bench, Event, F_CPU_HZ
from .buslog import LOG_EPOCH_S

LINKTYPE_IEEE802_15_4_TAP = 283
PCAP_MAGIC_NS = 0xA1B23C4D          # pcap with nanosecond timestamps
PCAP_VERSION = (2, 4)
SNAPLEN = 256                       # a PSDU is at most 127 bytes
TAP_VERSION = 0
TLV_FCS_TYPE, TLV_RSS, TLV_CHANNEL, TLV_SOF_TS, TLV_EOF_TS, TLV_LQI = 0, 1, 3, 5, 6, 10
FCS_TYPE_CRC16 = 1
CHANNEL_PAGE_2450 = 0
LQI_INTACT, LQI_DAMAGED = 255, 64   # harness/simbench/trx24.c
NS_PER_CYC = 1e9 / F_CPU_HZ
#: receptions that mean the frame was damaged on the air (docs/protocol.md, air rx reasons);
#: 'state', 'channel', 'loss', 'weak': the receiver did not take it, the air had it intact
DAMAGE_REASONS = ("crc", "collision", "jam")

# radio_proto.h: short addresses and the node ids that make the EUI-64s
TX_SHORT, RIM_SHORT_BASE = 0x0001, 0x0010
TX_NODE_ID, RIM_NODE_BASE = 0x00, 0x10
WHEELS = ("fl", "fr", "rl", "rr")
# vehicle_cfg.h: struct vehicle_cfg
VCFG_MAGIC, VCFG_BYTES = 0x54, 32


@dataclass(frozen=True)
class Vehicle:
    """The radio's security parameters, from the vehicle record."""
    channel: int
    pan: int
    eui_base: bytes          # over-the-air order, byte 0 = node id
    key: bytes

    def ext_addr(self, node_id: int) -> bytes:
        """A node's EUI-64 in over-the-air (least significant first) order."""
        return bytes([node_id]) + self.eui_base[1:]

    def nodes(self) -> dict[int, bytes]:
        """short address -> EUI-64 as written (most significant byte first)."""
        out = {TX_SHORT: self.ext_addr(TX_NODE_ID)[::-1]}
        for w in range(len(WHEELS)):
            out[RIM_SHORT_BASE + w] = self.ext_addr(RIM_NODE_BASE + w)[::-1]
        return out


def vehicle_from_image(elf: str | os.PathLike | None = None) -> Vehicle:
    """The vehicle record in an RFA1 image's .eeprom section (default: the transmitter's)."""
    from elftools.elf.elffile import ELFFile

    elf = Path(elf or paths.DEFAULT_IMAGES["transmitter"])
    with open(elf, "rb") as f:
        sec = ELFFile(f).get_section_by_name(".eeprom")
        data = sec.data() if sec is not None else b""
    if len(data) < VCFG_BYTES or data[0] != VCFG_MAGIC:
        raise ValueError(f"{elf}: no vehicle record in its .eeprom section")
    return Vehicle(channel=data[2], pan=data[4] | data[5] << 8, eui_base=bytes(data[6:14]),
                   key=bytes(data[14:30]))


def _tlv(kind: int, value: bytes) -> bytes:
    pad = (-len(value)) % 4
    return struct.pack("<HH", kind, len(value)) + value + bytes(pad)


def tap_header(channel: int, rss_dbm: float, lqi: int, sof_ns: int, eof_ns: int) -> bytes:
    tlvs = (_tlv(TLV_FCS_TYPE, bytes([FCS_TYPE_CRC16])) + _tlv(TLV_RSS, struct.pack("<f", rss_dbm))
            + _tlv(TLV_CHANNEL, struct.pack("<HB", channel, CHANNEL_PAGE_2450))
            + _tlv(TLV_LQI, bytes([lqi])) + _tlv(TLV_SOF_TS, struct.pack("<Q", sof_ns))
            + _tlv(TLV_EOF_TS, struct.pack("<Q", eof_ns)))
    return struct.pack("<BBH", TAP_VERSION, 0, 4 + len(tlvs)) + tlvs


class AirPcap:
    """Writes every frame on the bench's air to path as pcap, until closed. A frame is
    written once the bench has moved past its end (its receptions are known by then)."""

    def __init__(self, bench: Bench, path: str | os.PathLike):
        self.path = os.fspath(path)
        self._f = open(self.path, "wb")
        self._f.write(struct.pack("<IHHiIII", PCAP_MAGIC_NS, *PCAP_VERSION, 0, 0, SNAPLEN,
                                  LINKTYPE_IEEE802_15_4_TAP))
        self._bench = bench
        self._pending: list[Event] = []
        self._rx: dict[tuple[str, int], list[Event]] = {}
        self.frames = 0
        bench.add_listener(self._on_event)

    def _on_event(self, ev: Event) -> None:
        if self._pending and ev.t_cyc > self._pending[0].t_cyc:
            self._flush(ev.t_cyc)
        if ev.chip != "air":
            return
        if ev.kind == "frame":
            self._pending.append(ev)
        elif ev.kind == "rx":
            self._rx.setdefault((str(ev.fields["src"]), int(ev.fields["t0"])), []).append(ev)

    def _flush(self, before_cyc: int | None = None) -> None:
        keep = []
        for fr in self._pending:
            if before_cyc is not None and fr.t_cyc >= before_cyc:
                keep.append(fr)
                continue
            self._write(fr, self._rx.pop((str(fr.fields["src"]), int(fr.fields["t0"])), []))
        self._pending = keep

    def _write(self, fr: Event, rx: list[Event]) -> None:
        f = fr.fields
        psdu = bytes.fromhex(str(f["psdu"]))
        ok = [r for r in rx if str(r.fields.get("ok")) == "1"]
        damaged = [r for r in rx if str(r.fields.get("reason")) in DAMAGE_REASONS]
        best = max(ok or damaged or rx, key=lambda r: float(r.fields["rssi_dbm"]), default=None)
        rss = float(best.fields["rssi_dbm"]) if best is not None else float(f.get("dbm", 0.0))
        lqi = LQI_DAMAGED if damaged and not ok else LQI_INTACT
        sof_ns, eof_ns = round(int(f["t0"]) * NS_PER_CYC), round(fr.t_cyc * NS_PER_CYC)
        rec = tap_header(int(f["ch"]), rss, lqi, sof_ns, eof_ns) + psdu
        t_ns = int(LOG_EPOCH_S) * 10**9 + eof_ns
        self._f.write(struct.pack("<IIII", t_ns // 10**9, t_ns % 10**9, len(rec), len(rec)) + rec)
        self.frames += 1

    def close(self) -> None:
        if self._f is not None:
            self._bench.remove_listener(self._on_event)
            self._flush()
            self._f.close()
            self._f = None

    def mark_partial(self) -> str:
        """After an interrupted run: air.pcap -> air.partial.pcap (every record whole)."""
        from .buslog import partial_name
        self.close()
        new = partial_name(self.path)
        os.replace(self.path, new)
        self.path = new
        return new

    def __enter__(self) -> "AirPcap":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: dissectors that would misread the trigger chain's payloads (a Wireshark disabled_protos file)
NOT_ON_THE_AIR = ("zbee_nwk",)


def wireshark_tables(vehicle: Vehicle, key: bytes | None = None) -> dict[str, list[str]]:
    """The UAT rows Wireshark's IEEE 802.15.4 dissector needs to check the MICs:
    {'ieee802154_keys': [...], '802154_addresses': [...]} (each row as for tshark's
    ``-o uat:<table>:<row>`` and the table files of a configuration folder)."""
    k = (key if key is not None else vehicle.key).hex()
    return {"ieee802154_keys": [f'"{k}","0","No hash"'],
            "802154_addresses": [f'"{short:04x}","{vehicle.pan:04x}",{eui.hex()}'
                                 for short, eui in vehicle.nodes().items()]}


def config_folder(pcap_path: str | os.PathLike) -> Path:
    """air.pcap -> air.wireshark/, where trace --pcap puts the tables."""
    p = Path(pcap_path)
    return p.with_name(p.stem + ".wireshark")


def write_wireshark_config(folder: str | os.PathLike, vehicle: Vehicle | None = None,
                           key: bytes | None = None) -> Path:
    """A Wireshark configuration folder (``wireshark -C``'s profile, or
    ``WIRESHARK_CONFIG_DIR`` for tshark) with the key and address tables; returns it."""
    vehicle = vehicle or vehicle_from_image()
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    for table, rows in wireshark_tables(vehicle, key).items():
        (out / table).write_text("# written by harness/pcap.py for the bench's air capture\n"
                                 + "".join(r + "\n" for r in rows))
    # the trigger chain's payloads are its own (docs/radio_protocol.md), not ZigBee: Wireshark's
    # ZigBee NWK heuristic takes some of them for ZigBee frames and calls them malformed
    (out / "disabled_protos").write_text("".join(p + "\n" for p in NOT_ON_THE_AIR))
    return out
