"""The ground link's logic: the flight process's telemetry as packets, and telecommands
verified, carried out and reported (PUS service 1), independent of the transport
(:mod:`flightsw.ground.links`).

A telecommand goes through, in this order, and the first check it fails is reported with
its reason in an acceptance failure (1,2), nothing applied:

1. length (at least a header, what the header says, at most :data:`~packets.MAX_TC_LEN`),
2. header (a TC, version 0, a secondary header, unsegmented; PUS-C),
3. APID (:data:`~packets.APID_TC`),
4. CRC-16 over the whole packet,
5. service and subtype (a known request),
6. arguments (their lengths, encodings and ranges),
7. sequence count: it must come after the last accepted one (a forward window of half the
   14-bit count); the new count is persisted before acceptance is reported, so a replay is
   refused across restarts too.

Then acceptance (1,1), start (1,3), and the request is handed to the same
:class:`~flightsw.telecommands.Telecommands` as the Unix socket's: validated by building what
the tick will build, persisted, then completed (1,7), or completion failed (1,8) with the
flight software's reason. All four reports are sent whatever the TC's acknowledgement flags.
Nothing here raises to the caller: a link thread hands in bytes and gets reports back.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fastcrc import crc16  # spacepackets' own CRC (IBM-3740: CRC-16/CCITT, init 0xFFFF)
from spacepackets.ccsds.spacepacket import (
    CCSDS_HEADER_LEN,
    PacketId,
    PacketSeqCtrl,
    PacketType,
    SequenceFlags,
    SpacePacketHeader,
)
from spacepackets.ecss.pus_1_verification import (
    ErrorCode,
    FailureNotice,
    MessageSubtype,
    Service1Tm,
    VerificationParams,
)
from spacepackets.ecss.req_id import RequestId
from spacepackets.ecss.tm import PusTm

from flightsw.durable import atomic_write_text
from flightsw.ground import packets as pk

log = logging.getLogger("adcs.ground")

SEQ_MODULO = 1 << 14
FORWARD_WINDOW = SEQ_MODULO // 2
PUS_C = 2
TC_SECONDARY_LEN = 5  # PUS-C: version + ack flags, service, subtype, source id


class Rejected(Exception):
    def __init__(self, failure: pk.Failure, reason: str) -> None:
        super().__init__(reason)
        self.failure = failure
        self.reason = reason


REASON_SIZE = 160  # bytes of a failure's reason in a report


def failure_data(code: pk.Failure, reason: str) -> FailureNotice:
    """The failure notice of a report: a 16-bit code, then the reason (UTF-8, NUL-padded)."""
    return FailureNotice(ErrorCode(pfc=16, val=int(code)), pk.fixed_text(reason, REASON_SIZE))


class SequenceGuard:
    """The last accepted telecommand sequence count, persisted (``path``) when given."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self.last: int | None = None
        if path is not None and path.exists():
            try:
                self.last = int(json.loads(path.read_text())["last"]) % SEQ_MODULO
            except (OSError, ValueError, KeyError, TypeError) as exc:
                log.error("%s unreadable (%s): any sequence count is accepted once", path, exc)

    def check(self, seq: int) -> None:
        if self.last is None:
            return
        ahead = (seq - self.last) % SEQ_MODULO
        if not 0 < ahead < FORWARD_WINDOW:
            raise Rejected(
                pk.Failure.REPLAYED_SEQUENCE,
                f"sequence count {seq} does not follow the last accepted {self.last}: "
                f"a replay, or ground's count restarted (continue from "
                f"{(self.last + 1) % SEQ_MODULO})",
            )

    def accept(self, seq: int) -> None:
        if self.path is not None:
            try:
                atomic_write_text(self.path, json.dumps({"apid": pk.APID_TC, "last": seq}) + "\n")
            except OSError as exc:
                raise Rejected(
                    pk.Failure.INTERNAL, f"the sequence count could not be persisted: {exc}"
                ) from None
        self.last = seq


class GroundService:
    """Packets to ground from the flight process, and telecommands from it.

    ``send`` takes each finished telemetry packet (a link's non-blocking queue);
    ``handle`` answers a DHCS request (``Telecommands.handle``); ``utc_now`` is the
    flight process's clock."""

    def __init__(
        self,
        send: Callable[[bytes], None],
        handle: Callable[[dict[str, Any]], dict[str, Any]],
        utc_now: Callable[[], float],
        state_dir: Path | None = None,
    ) -> None:
        self.send = send
        self.handle = handle
        self.utc_now = utc_now
        self.sequence = SequenceGuard(state_dir / "tc_sequence.json" if state_dir else None)
        # The packet counters (the tick's telemetry and the link's reports), and one
        # telecommand accepted at a time: two locks, so that the tick never waits for a
        # telecommand's sequence count to be persisted.
        self._counters = threading.Lock()
        self._accepting = threading.Lock()
        self._seq: dict[int, int] = {}
        self._type_counter: dict[tuple[int, int, int], int] = {}
        self.counts = {
            "tm": 0,
            "tc_accepted": 0,
            "tc_rejected": 0,
            "tc_completed": 0,
            "tc_failed": 0,
            "send_errors": 0,
        }

    # --- telemetry --------------------------------------------------------------------------

    def _next(self, apid: int, service: int, subtype: int) -> tuple[int, int]:
        """The next sequence count of ``apid`` and message counter of its type (hold
        ``_counters``)."""
        seq = self._seq.get(apid, 0)
        self._seq[apid] = (seq + 1) % SEQ_MODULO
        key = (apid, service, subtype)
        counter = self._type_counter.get(key, 0)
        self._type_counter[key] = (counter + 1) % 65536
        return seq, counter

    def _emit(self, apid: int, service: int, subtype: int, data: bytes, utc: float) -> None:
        with self._counters:
            seq, counter = self._next(apid, service, subtype)
            packet = PusTm(
                service=service,
                message_subtype=subtype,
                timestamp=pk.cuc_time(utc),
                source_data=data,
                apid=apid,
                seq_count=seq,
                message_counter=counter,
            ).pack()
            self.counts["tm"] += 1
        self._send(bytes(packet))

    def _send(self, packet: bytes) -> None:
        try:
            self.send(packet)
        except Exception as exc:  # a link's fault is counted, never the tick's end
            self.counts["send_errors"] += 1
            log.debug("telemetry not sent: %s", exc)

    def tick(self, hk_record) -> None:
        """The housekeeping and ADS packets of one tick's record."""
        self._emit(*_kind(pk.HK), pk.pack_fields(pk.HK, pk.hk_raw(hk_record)), hk_record.t)
        self._emit(*_kind(pk.ADS), pk.pack_fields(pk.ADS, pk.ads_raw(hk_record)), hk_record.t)

    def event(self, event: str, severity: str, text: str) -> None:
        data = pk.pack_fields(pk.EVENT, {"event_id": int(pk.Event[event]), "event_text": text})
        self._emit(
            pk.APID_EVENT, pk.EVENT_SERVICE, int(pk.Severity[severity]), data, self.utc_now()
        )

    # --- telecommands -----------------------------------------------------------------------

    def _report(self, req: RequestId, subtype: MessageSubtype, failure=None) -> None:
        with self._counters:
            seq, counter = self._next(pk.APID_VERIFICATION, pk.VERIFICATION_SERVICE, subtype)
        params = VerificationParams(req, failure_notice=failure)
        tm = Service1Tm(
            apid=pk.APID_VERIFICATION,
            message_subtype=subtype,
            timestamp=pk.cuc_time(self.utc_now()),
            verif_params=params,
            seq_count=seq,
        )
        tm.pus_tm.pus_tm_sec_header.message_counter = counter
        self._send(bytes(tm.pack()))

    def telecommand(self, data: bytes) -> bool:
        """Verify, carry out and report one telecommand; True when it completed."""
        req = _request_id(data)
        try:
            with self._accepting:
                kind, values = self._accept(data)
        except Rejected as r:
            self.counts["tc_rejected"] += 1
            log.warning("telecommand refused (%s): %s", r.failure.name, r.reason)
            self._report(
                req, MessageSubtype.TM_ACCEPTANCE_FAILURE, failure_data(r.failure, r.reason)
            )
            return False
        except Exception as exc:  # a bug here must not end the link thread, nor hide
            log.exception("telecommand check raised")
            self._report(
                req,
                MessageSubtype.TM_ACCEPTANCE_FAILURE,
                failure_data(pk.Failure.INTERNAL, f"{type(exc).__name__}: {exc}"),
            )
            return False
        self.counts["tc_accepted"] += 1
        self._report(req, MessageSubtype.TM_ACCEPTANCE_SUCCESS)
        self._report(req, MessageSubtype.TM_START_SUCCESS)
        reply = self.handle(pk.request_of(kind, values))
        if reply.get("ok"):
            self.counts["tc_completed"] += 1
            self._report(req, MessageSubtype.TM_COMPLETION_SUCCESS)
            return True
        self.counts["tc_failed"] += 1
        self._report(
            req,
            MessageSubtype.TM_COMPLETION_FAILURE,
            failure_data(pk.Failure.REFUSED, str(reply.get("error", "refused"))),
        )
        return False

    def _accept(self, data: bytes) -> tuple[pk.PacketKind, dict[str, Any]]:
        if len(data) < CCSDS_HEADER_LEN + TC_SECONDARY_LEN + 2:
            raise Rejected(pk.Failure.BAD_LENGTH, f"{len(data)} bytes: too short for a telecommand")
        header = SpacePacketHeader.unpack(data)
        if header.packet_len != len(data) or len(data) > pk.MAX_TC_LEN:
            raise Rejected(
                pk.Failure.BAD_LENGTH,
                f"{len(data)} bytes received, the header says {header.packet_len}"
                + (f" (at most {pk.MAX_TC_LEN})" if len(data) > pk.MAX_TC_LEN else ""),
            )
        if (
            header.packet_type != PacketType.TC
            or header.ccsds_version != 0
            or not header.sec_header_flag
            or header.seq_flags != SequenceFlags.UNSEGMENTED
        ):
            raise Rejected(
                pk.Failure.BAD_HEADER, "not an unsegmented version-0 TC with a secondary header"
            )
        if header.apid != pk.APID_TC:
            raise Rejected(
                pk.Failure.ILLEGAL_APID, f"APID {header.apid} is not the ADCS's ({pk.APID_TC})"
            )
        if crc16.ibm_3740(bytes(data)) != 0:
            raise Rejected(pk.Failure.BAD_CRC, "CRC-16 does not match")
        sec = data[CCSDS_HEADER_LEN : CCSDS_HEADER_LEN + TC_SECONDARY_LEN]
        if sec[0] >> 4 != PUS_C:
            raise Rejected(pk.Failure.BAD_HEADER, f"PUS version {sec[0] >> 4}, expected {PUS_C}")
        service, subtype = sec[1], sec[2]
        kind = pk.TC_BY_SUBTYPE.get(subtype)
        if service != pk.TC_SERVICE or kind is None:
            raise Rejected(pk.Failure.ILLEGAL_COMMAND, f"no telecommand ({service},{subtype})")
        app = data[CCSDS_HEADER_LEN + TC_SECONDARY_LEN : -2]
        try:
            values = pk.check_arguments(kind, pk.unpack_fields(kind, app))
        except pk.DecodeError as e:
            raise Rejected(e.failure, str(e)) from None
        self.sequence.check(header.seq_count)
        self.sequence.accept(header.seq_count)
        return kind, values


def _kind(k: pk.PacketKind) -> tuple[int, int, int]:
    return k.apid, k.service, k.subtype


def _request_id(data: bytes) -> RequestId:
    """The request ID a report names: the packet's first four octets, as far as they came."""
    if len(data) >= 4:
        return RequestId.unpack(data[:4])
    return RequestId(PacketId(PacketType.TC, True, 0), PacketSeqCtrl(SequenceFlags.UNSEGMENTED, 0))


def telecommand(kind_name: str, values: dict[str, Any], seq: int, apid: int = pk.APID_TC) -> bytes:
    """A telecommand as ground sends it (tests, tools): PUS-C, CRC-16."""
    from spacepackets.ecss.tc import PusTc

    kind = next(k for k in pk.TELECOMMANDS if k.name == kind_name)
    return bytes(
        PusTc(
            service=kind.service,
            message_subtype=kind.subtype,
            app_data=pk.tc_source_data(kind, values),
            apid=apid,
            seq_count=seq % SEQ_MODULO,
        ).pack()
    )
