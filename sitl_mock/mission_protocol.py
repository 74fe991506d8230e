"""The vehicle side of the MAVLink mission protocol, as a state machine that does no I/O.

Fed received messages with the current wall time (:meth:`MissionServer.handle`), and polled at its deadline
(:meth:`MissionServer.poll`), it returns the messages to send. It keeps one store per mission type (mission,
fence, rally) and runs at most one transfer at a time:

- **upload** — MISSION_COUNT → the vehicle requests each item (MISSION_REQUEST_INT; legacy MISSION_REQUEST for
  the ArduPilot flavor) → MISSION_ITEM_INT (or legacy MISSION_ITEM) … → MISSION_ACK. Items are staged; the stored
  mission is replaced only when the last item has arrived and every item was accepted, so an error leaves the
  old mission intact. An item that arrives out of order is answered by re-requesting the expected one
  (ArduPilot flavor: MISSION_ACK MAV_MISSION_INVALID_SEQUENCE first, then carry on; PX4 flavor: an item from
  the future aborts with that error). Silence re-requests the expected item every ``rerequest_s`` (0.2 s: MAVSDK
  needs it on lossy links), ``retries`` times, then gives up with MAV_MISSION_OPERATION_CANCELLED. PX4 flavor:
  when the last item arrives again after the final ACK, the ACK is repeated; it is also repeated
  ``FINAL_ACK_REPEATS`` times unasked, ``rerequest_s`` apart, until the ground station sends its next transfer
  message. ArduPilot flavor, as ArduPilot: an item while no upload runs (the last one re-sent because the final
  ACK was lost, too) is answered MAV_MISSION_ERROR, and the final ACK is never repeated. The final ACK
  carries ``opaque_id``, a CRC-32 of the stored items (never 0), also reported in MISSION_COUNT on download and
  MISSION_CURRENT.mission_id.
- **download** — MISSION_REQUEST_LIST → MISSION_COUNT → the ground station requests items in any order
  (MISSION_REQUEST_INT → MISSION_ITEM_INT, legacy MISSION_REQUEST → MISSION_ITEM) → its MISSION_ACK ends it.
  The ArduPilot flavor returns item 0 as home and location frames as their non-INT variants (6 → 3),
  a return-to-launch item with frame 0.
- **clear** — MISSION_CLEAR_ALL (one type or all) → MISSION_ACK.

Refusals (MISSION_ACK): MAV_MISSION_NO_SPACE for a count above the store's capacity (and, ArduPilot flavor,
for any upload before ``ready_at``); MAV_MISSION_DENIED for a transfer from another ground station while one is
running; MAV_MISSION_UNSUPPORTED_FRAME / MAV_MISSION_UNSUPPORTED for an item this vehicle cannot fly
(:func:`sitl_mock.mission_items.check_item`); MAV_MISSION_INVALID_SEQUENCE for a request of an item that does
not exist. A new transfer from the same ground station replaces its own running one.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.mavext import MissionAck, MissionCount
from sitl_mock.mission_items import (
    ALL_TYPES,
    FENCE,
    MISSION,
    MISSION_TYPES,
    NON_INT_FRAME,
    RALLY,
    MissionItem,
    check_item,
    item_from_int,
    item_from_legacy,
    item_to_int,
    item_to_legacy,
)

#: silence after which the vehicle re-requests the expected upload item, wall s
REREQUEST_S = 0.2
#: re-requests before an upload is given up
RETRIES = 25
#: a download with no request for this long is over, wall s
DOWNLOAD_IDLE_S = 5.0
#: how long the final ACK of an upload is repeated when the last item arrives again, wall s
FINAL_ACK_MEMORY_S = 5.0
#: unasked repeats of an upload's final ACK, REREQUEST_S apart (MAVSDK never re-sends the last item, so a lost
#: final ACK would end its upload in a timeout); cancelled by the next transfer message of that ground station
FINAL_ACK_REPEATS = 2
#: default store capacities, items per mission type
DEFAULT_CAPACITY = {MISSION: 1000, FENCE: 128, RALLY: 32}

Partner = tuple[int, int]  # (system id, component id) of a ground station


def mission_id(items: tuple[MissionItem, ...]) -> int:
    """The opaque id of a stored list of items: CRC-32 of their fields, never 0 (0 means "no mission")."""
    if not items:
        return 0
    crc = 0
    for item in items:
        crc = zlib.crc32(struct.pack("<HHHBBffffiifB", item.seq, item.frame, item.command, item.current,
                                     item.autocontinue, item.param1, item.param2, item.param3, item.param4,
                                     item.x, item.y, item.z, item.mission_type), crc)
    return crc or 1


@dataclass
class _Upload:
    partner: Partner
    mission_type: int
    count: int
    last_rx: float
    items: list[MissionItem] = field(default_factory=list)
    retries: int = 0


@dataclass
class _Download:
    partner: Partner
    mission_type: int
    last_rx: float


@dataclass
class _FinalAck:
    partner: Partner
    mission_type: int
    last_seq: int
    opaque_id: int
    until: float
    next_repeat: float
    repeats_left: int = FINAL_ACK_REPEATS


@dataclass
class ProtocolCounters:
    uploads: int = 0
    downloads: int = 0
    refused: int = 0
    rerequests: int = 0
    timeouts: int = 0
    ignored: int = 0


class MissionServer:
    """The mission stores of one vehicle and the transfer that is running on them."""

    def __init__(
        self,
        sysid: int,
        *,
        ardupilot: bool = False,
        home_item: Callable[[], MissionItem] | None = None,
        capacity: dict[int, int] | None = None,
        ready_at: float = 0.0,
        rerequest_s: float = REREQUEST_S,
        retries: int = RETRIES,
    ) -> None:
        """``home_item`` gives item 0 of an ArduPilot download; ``ready_at`` is the wall time uploads open."""
        self.sysid = sysid
        self.ardupilot = ardupilot
        self.home_item = home_item
        self.capacity = dict(DEFAULT_CAPACITY if capacity is None else capacity)
        self.ready_at = ready_at
        self.rerequest_s = rerequest_s
        self.retries = retries
        self.stores: dict[int, tuple[MissionItem, ...]] = {t: () for t in MISSION_TYPES}
        self.ids: dict[int, int] = {t: 0 for t in MISSION_TYPES}
        self.counters = ProtocolCounters()
        self._upload: _Upload | None = None
        self._download: _Download | None = None
        self._final: _FinalAck | None = None
        self._changed: list[int] = []

    # ------------------------------------------------------------------------------------------------ API

    def take_changes(self) -> list[int]:
        """Mission types whose stored items changed since the last call."""
        changed, self._changed = self._changed, []
        return changed

    @property
    def busy(self) -> bool:
        return self._upload is not None or self._download is not None

    def deadline(self) -> float | None:
        """Wall time at which :meth:`poll` has something to do, or None."""
        times = []
        if self._upload is not None:
            times.append(self._upload.last_rx + self.rerequest_s)
        if self._download is not None:
            times.append(self._download.last_rx + DOWNLOAD_IDLE_S)
        if self._final is not None and self._final.repeats_left > 0:
            times.append(self._final.next_repeat)
        return min(times) if times else None

    def poll(self, now: float) -> list[Any]:
        """Re-requests and timeouts due at ``now``."""
        out: list[Any] = []
        upload = self._upload
        if upload is not None and now >= upload.last_rx + self.rerequest_s:
            if upload.retries >= self.retries:
                self.counters.timeouts += 1
                self._upload = None
                out.append(self._ack(upload.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED, upload.mission_type))
            else:
                upload.retries += 1
                upload.last_rx = now
                self.counters.rerequests += 1
                out.append(self._request(upload, len(upload.items)))
        download = self._download
        if download is not None and now >= download.last_rx + DOWNLOAD_IDLE_S:
            self.counters.timeouts += 1
            self._download = None
        final = self._final
        if final is not None and final.repeats_left > 0 and now >= final.next_repeat:
            final.repeats_left -= 1
            final.next_repeat = now + self.rerequest_s
            out.append(self._ack(final.partner, mavlink.MAV_MISSION_ACCEPTED, final.mission_type, final.opaque_id))
        return out

    def handle(self, msg: Any, now: float) -> list[Any]:
        """Answer one mission-protocol message (addressed to this vehicle); other messages give []."""
        kind = msg.get_type()
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        handler = self._HANDLERS.get(kind)
        if handler is None:
            return []
        final = self._final
        if final is not None and final.partner == partner and kind not in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            final.repeats_left = 0  # the ground station has moved on: it got the ACK
        return handler(self, msg, partner, now)

    # ------------------------------------------------------------------------------------------------ helpers

    def _ack(self, partner: Partner, result: int, mission_type: int, opaque_id: int = 0) -> MissionAck:
        return MissionAck(partner[0], partner[1], int(result), mission_type, opaque_id)

    def _request(self, upload: _Upload, seq: int) -> Any:
        if self.ardupilot:
            return mavlink.MAVLink_mission_request_message(upload.partner[0], upload.partner[1], seq,
                                                           upload.mission_type)
        return mavlink.MAVLink_mission_request_int_message(upload.partner[0], upload.partner[1], seq,
                                                           upload.mission_type)

    def _refuse(self, partner: Partner, result: int, mission_type: int) -> list[Any]:
        self.counters.refused += 1
        return [self._ack(partner, result, mission_type)]

    def _other_transfer(self, partner: Partner) -> bool:
        """True if a transfer of another ground station is running."""
        running = self._upload or self._download
        return running is not None and running.partner != partner

    # ------------------------------------------------------------------------------------------------ upload

    def _on_count(self, msg: Any, partner: Partner, now: float) -> list[Any]:
        mission_type = msg.mission_type
        if mission_type not in MISSION_TYPES:
            return self._refuse(partner, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
        if self._other_transfer(partner):
            return self._refuse(partner, mavlink.MAV_MISSION_DENIED, mission_type)
        self._download = None
        self._upload = None
        if self.ardupilot and now < self.ready_at:
            return self._refuse(partner, mavlink.MAV_MISSION_NO_SPACE, mission_type)
        if msg.count > self.capacity.get(mission_type, 0):
            return self._refuse(partner, mavlink.MAV_MISSION_NO_SPACE, mission_type)
        if msg.count == 0:
            return self._store(partner, mission_type, (), now)
        self._final = None
        upload = _Upload(partner, mission_type, msg.count, now)
        self._upload = upload
        return [self._request(upload, 0)]

    def _on_item(self, msg: Any, partner: Partner, now: float) -> list[Any]:
        upload = self._upload
        if upload is None or upload.partner != partner or msg.mission_type != upload.mission_type:
            if self.ardupilot:  # ArduPilot: an item while it is not receiving one is an error
                self.counters.ignored += 1
                return [self._ack(partner, mavlink.MAV_MISSION_ERROR, msg.mission_type)]
            final = self._final
            if (final is not None and final.partner == partner and msg.seq == final.last_seq
                    and msg.mission_type == final.mission_type and now < final.until):
                return [self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, final.mission_type, final.opaque_id)]
            self.counters.ignored += 1
            return []
        expected = len(upload.items)
        if msg.seq != expected:
            self.counters.ignored += 1
            if self.ardupilot:
                upload.last_rx = now
                return [self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, upload.mission_type),
                        self._request(upload, expected)]
            if msg.seq > expected:
                self._upload = None
                return self._refuse(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, upload.mission_type)
            upload.last_rx = now
            return [self._request(upload, expected)] if msg.seq == expected - 1 else []
        item = item_from_int(msg) if msg.get_type() == "MISSION_ITEM_INT" else item_from_legacy(msg)
        result = check_item(item)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self._upload = None
            return self._refuse(partner, result, upload.mission_type)
        upload.items.append(item)
        upload.last_rx, upload.retries = now, 0
        if len(upload.items) < upload.count:
            return [self._request(upload, len(upload.items))]
        self._upload = None
        return self._store(partner, upload.mission_type, tuple(upload.items), now)

    def _store(self, partner: Partner, mission_type: int, items: tuple[MissionItem, ...], now: float) -> list[Any]:
        self.stores[mission_type] = items
        self.ids[mission_type] = mission_id(items)
        self._changed.append(mission_type)
        self.counters.uploads += 1
        opaque = self.ids[mission_type]
        if items and not self.ardupilot:
            self._final = _FinalAck(partner, mission_type, len(items) - 1, opaque, now + FINAL_ACK_MEMORY_S,
                                    now + self.rerequest_s)
        return [self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mission_type, opaque)]

    # ------------------------------------------------------------------------------------------------ download

    def _on_request_list(self, msg: Any, partner: Partner, now: float) -> list[Any]:
        mission_type = msg.mission_type
        if mission_type not in MISSION_TYPES:
            return self._refuse(partner, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
        if self._other_transfer(partner):
            return self._refuse(partner, mavlink.MAV_MISSION_DENIED, mission_type)
        self._upload = None
        items = self.stores[mission_type]
        count = len(items)
        self._download = _Download(partner, mission_type, now) if count else None
        self.counters.downloads += 1
        return [MissionCount(partner[0], partner[1], count, mission_type, self.ids[mission_type])]

    def _download_item(self, mission_type: int, seq: int) -> tuple[MissionItem, int | None]:
        """Item ``seq`` as this flavor reports it, and the frame to send it with (None: its own)."""
        item = self.stores[mission_type][seq]
        if not self.ardupilot:
            return item, None
        if seq == 0 and mission_type == MISSION and self.home_item is not None:
            item = self.home_item()
        if item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return item, mavlink.MAV_FRAME_GLOBAL
        return item, NON_INT_FRAME.get(item.frame)

    def _on_request(self, msg: Any, partner: Partner, now: float) -> list[Any]:
        mission_type = msg.mission_type
        if mission_type not in MISSION_TYPES:
            return self._refuse(partner, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
        download = self._download
        if download is not None and download.partner == partner:
            download.last_rx = now
        elif self._upload is not None and self._upload.partner != partner:
            return self._refuse(partner, mavlink.MAV_MISSION_DENIED, mission_type)
        if not 0 <= msg.seq < len(self.stores[mission_type]):
            return self._refuse(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type)
        item, frame = self._download_item(mission_type, msg.seq)
        if msg.get_type() == "MISSION_REQUEST_INT":
            return [item_to_int(item, partner[0], partner[1], frame)]
        return [item_to_legacy(item, partner[0], partner[1], frame)]

    def _on_ack(self, msg: Any, partner: Partner, now: float) -> list[Any]:
        if self._download is not None and self._download.partner == partner:
            self._download = None
        elif self._upload is not None and self._upload.partner == partner:
            self._upload = None  # the ground station cancelled its upload; the old mission stays
        return []

    def _on_clear(self, msg: Any, partner: Partner, now: float) -> list[Any]:
        mission_type = msg.mission_type
        if mission_type != ALL_TYPES and mission_type not in MISSION_TYPES:
            return self._refuse(partner, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
        if self._other_transfer(partner):
            return self._refuse(partner, mavlink.MAV_MISSION_DENIED, mission_type)
        self._upload = self._download = None
        for kind in MISSION_TYPES if mission_type == ALL_TYPES else (mission_type,):
            self.stores[kind] = ()
            self.ids[kind] = 0
            self._changed.append(kind)
        return [self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mission_type)]

    _HANDLERS: ClassVar[dict[str, Callable[[MissionServer, Any, Partner, float], list[Any]]]] = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_ITEM": _on_item,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_REQUEST": _on_request,
        "MISSION_ACK": _on_ack,
        "MISSION_CLEAR_ALL": _on_clear,
    }
