"""The MAVLink mission-transfer protocol (upload, download, clear) and COMMAND_LONG, as state machines with no I/O.

Each machine is fed the messages that arrived and the current time, and answers with a ``Step``: the messages
to send now and the time by which it wants to be polled again (its next deadline). It never reads a clock,
opens a socket or sleeps: one asyncio driver (``link.ground_link``) runs all of them; tests run them with a
fake clock. Replies are filtered by source (the vehicle's system and component) and target (us, or broadcast).

Upload (MISSION_COUNT → MISSION_REQUEST[_INT] n → MISSION_ITEM_INT n → MISSION_ACK)::

    COUNTING ──request 0──▶ SENDING ──ACK ACCEPTED after the last item──▶ DONE
     │  ▲ ▲                   │  │
     │  │ └── 1.5 s silent ───┘  └── 250 ms silent: resend the last item
     │  └── NO_SPACE while the autopilot is starting: resend COUNT after 1 s
     └── 500 ms unanswered: resend COUNT          (any state: retries spent → FAILED; cancel → CANCELLED)

Timeouts: the specification's constants are ``TIMEOUT_S`` (1500 ms), ``ITEM_TIMEOUT_S`` (250 ms) and
``MAX_RETRIES`` (5). A COMMAND_LONG waits 1500 ms for its ACK, 5 times. A mission transfer is as patient —
it gives up after 7.5–9 s without progress, as 5 retries of 1500 ms would — but re-sends more often, which is
what makes a 20 %-lossy link work: the opening packet (COUNT, REQUEST_LIST, CLEAR_ALL) every 500 ms
(``HANDSHAKE_TIMEOUT_S``, ``HANDSHAKE_RETRIES``), an item or item request after 250 ms of silence
(``ITEM_TIMEOUT_S``, ``ITEM_RETRIES``).
Any sign of progress (a request answered, an item received) restores the full budget. An upload silent for a
default timeout mid-transfer starts again with MISSION_COUNT (the vehicle may have dropped it, e.g. on a late
duplicate of an earlier MISSION_ACK), and so does one that sees the vehicle answer a stale REQUEST_LIST, or say
it is not receiving (MAV_MISSION_ERROR, OPERATION_CANCELLED: ArduPilot's answer to the last item re-sent after its
final ACK was lost, or to a late duplicate of an earlier upload's item); at most MAX_RETRIES restarts per upload.

Download (MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT n → MISSION_ITEM[_INT] n → MISSION_ACK)
and clear (MISSION_CLEAR_ALL → MISSION_ACK) follow the same pattern, and pass over up to MAX_RETRIES refusals that
say the vehicle is not receiving (late answers to an earlier upload). Any state can be cancelled.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from link.codec import Message, extension_u32, mavlink
from link.errors import (
    CommandRejected,
    InvalidCommand,
    LinkError,
    LinkTimeout,
    MissionRejected,
    RemoteProtocolError,
    TransferCancelled,
)
from link.mission import MissionItem, item_from_message, packed_item, validate_mission

__all__ = [
    "HANDSHAKE_RETRIES",
    "HANDSHAKE_TIMEOUT_S",
    "ITEM_RETRIES",
    "ITEM_TIMEOUT_S",
    "MAX_RETRIES",
    "NO_SPACE_RETRY_S",
    "NO_SPACE_WINDOW_S",
    "RESTART_AFTER",
    "TIMEOUT_S",
    "CommandTransfer",
    "DownloadResult",
    "MissionClear",
    "MissionDownload",
    "MissionUpload",
    "State",
    "Step",
    "UploadResult",
]

#: the mission protocol's default timeout: for an answer to COUNT, REQUEST_LIST, CLEAR_ALL, COMMAND_LONG, s
TIMEOUT_S = 1.5
#: the mission protocol's per-item timeout: silence during the item exchange before re-sending, s
ITEM_TIMEOUT_S = 0.25
#: how often a packet is re-sent before the transfer gives up
MAX_RETRIES = 5
#: how long after the first MISSION_ACK NO_SPACE to an upload's COUNT we keep retrying (autopilot starting), s
NO_SPACE_WINDOW_S = 15.0
#: the pause before re-sending COUNT after NO_SPACE, s
NO_SPACE_RETRY_S = 1.0
#: re-sends allowed without progress during the item exchange: packets go out every ITEM_TIMEOUT_S, and the
#: transfer gives up after the same silence as MAX_RETRIES default timeouts (5 × 1.5 s), so that a 20 %-lossy
#: link (36 % of request/answer pairs lost) still completes long missions
ITEM_RETRIES = MAX_RETRIES * round(TIMEOUT_S / ITEM_TIMEOUT_S)
#: silent item timeouts after which an upload restarts with MISSION_COUNT (a vehicle whose transfer state was
#: reset — e.g. by a late duplicate of an earlier MISSION_ACK — ignores items until it sees a new COUNT)
RESTART_AFTER = round(TIMEOUT_S / ITEM_TIMEOUT_S)
#: the opening packet of a transfer (COUNT, REQUEST_LIST, CLEAR_ALL) is re-sent this often while unanswered, s,
HANDSHAKE_TIMEOUT_S = TIMEOUT_S / 3
#: … up to this many times: the patience of 1 + MAX_RETRIES default timeouts, with more tries (at 20 % loss each
#: way, six tries all fail for 0.2 % of transfers; eighteen, for 1e-8)
HANDSHAKE_RETRIES = (1 + MAX_RETRIES) * 3 - 1

_ACK = mavlink.MAVLINK_MSG_ID_MISSION_ACK
_REQUEST = mavlink.MAVLINK_MSG_ID_MISSION_REQUEST
_REQUEST_INT = mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT
_ITEM = mavlink.MAVLINK_MSG_ID_MISSION_ITEM
_ITEM_INT = mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT
_COUNT = mavlink.MAVLINK_MSG_ID_MISSION_COUNT
_COMMAND_ACK = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
_ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
_NO_SPACE = mavlink.MAV_MISSION_NO_SPACE
_INVALID_SEQUENCE = mavlink.MAV_MISSION_INVALID_SEQUENCE
_CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED
#: refusals that say the vehicle has no transfer of ours running, not what it thinks of our mission
_NOT_RECEIVING = (mavlink.MAV_MISSION_ERROR, _CANCELLED)
#: byte offsets of the opaque_id extension (absent from pymavlink 2.4.50) in MISSION_ACK and MISSION_COUNT
_ACK_OPAQUE_ID_OFFSET = 4
_COUNT_OPAQUE_ID_OFFSET = 5


class State(enum.Enum):
    """Where a transfer is."""

    IDLE = "idle"
    COUNTING = "counting"  # upload: COUNT sent, waiting for the first request
    SENDING = "sending"  # upload: answering requests, waiting for the final ACK
    LISTING = "listing"  # download: REQUEST_LIST sent, waiting for COUNT
    RECEIVING = "receiving"  # download: requesting items
    CLEARING = "clearing"  # clear: CLEAR_ALL sent, waiting for ACK
    COMMANDING = "commanding"  # command: COMMAND_LONG sent, waiting for COMMAND_ACK
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


_IDLE, _COUNTING, _SENDING = State.IDLE, State.COUNTING, State.SENDING


class Step(NamedTuple):
    """What a machine wants now: ``send`` these messages, and be polled again at ``deadline`` (None: finished).

    A named tuple (immutable, and made at every packet: cheaper than a frozen dataclass)."""

    send: tuple[Message, ...] = ()
    deadline: float | None = None


#: ``_new_step(Step, (send, deadline))``: a Step made by tuple's own constructor (the named tuple's ``__new__`` is
#: a Python function; this is on the path of every request of an upload)
_new_step = tuple.__new__


@dataclass(frozen=True)
class UploadResult:
    """A finished upload: ``count`` items; ``opaque_id`` the vehicle gave the new mission (0 if unsupported);
    ``resent`` packets re-sent on timeouts; ``duplicate_requests`` requests answered more than once;
    ``skipped``: nothing was sent, the vehicle already had this mission; ``verified``: downloaded and compared."""

    sysid: int
    mission_type: int
    count: int
    opaque_id: int
    resent: int
    duplicate_requests: int
    skipped: bool = False
    verified: bool = False


@dataclass(frozen=True)
class DownloadResult:
    """A finished download: the ``items``, the vehicle's ``opaque_id`` (0 if unsupported), ``resent`` requests."""

    sysid: int
    mission_type: int
    items: tuple[MissionItem, ...]
    opaque_id: int
    resent: int


@dataclass
class _Peer:
    own_system: int
    own_component: int
    target_system: int
    target_component: int

    def accepts(self, message: Message) -> bool:
        """From the vehicle's (system, component) and addressed to us or broadcast."""
        header = message.get_header()
        if header.srcSystem != self.target_system:
            return False
        if self.target_component and header.srcComponent != self.target_component:
            return False
        target_system = getattr(message, "target_system", 0)
        if target_system not in (0, self.own_system):
            return False
        target_component = getattr(message, "target_component", 0)
        return target_component in (0, self.own_component)


@dataclass
class _Machine:
    """What every transfer shares: state, retries, outcome."""

    peer: _Peer
    what: str
    state: State = State.IDLE
    error: LinkError | None = None
    retries: int = 0
    resent: int = 0
    started_at: float = 0.0
    deadline: float | None = None
    _last_sent: tuple[Message, ...] = field(default=(), repr=False)
    _stale_refusals: int = 0

    @property
    def done(self) -> bool:
        """Whether the transfer is over (succeeded, failed or cancelled)."""
        state = self.state  # identity tests: an Enum's hash (a set lookup) runs Python code, on every packet
        return state is State.DONE or state is State.FAILED or state is State.CANCELLED

    @property
    def sysid(self) -> int:
        return self.peer.target_system

    def _arm(self, now: float, timeout: float, send: tuple[Message, ...]) -> Step:
        self.deadline = now + timeout
        if send:
            self._last_sent = send
        return _new_step(Step, (send, self.deadline))

    def _wait(self) -> Step:
        return _new_step(Step, ((), self.deadline))

    def _stale(self, result: int) -> bool:
        """Whether a refused MISSION_ACK ``result`` may be a late answer to an earlier transfer (the vehicle says
        it is not receiving, e.g. ArduPilot's ERROR for a duplicated item of the last upload), to be passed over:
        at most MAX_RETRIES times per transfer."""
        if result not in _NOT_RECEIVING or self._stale_refusals >= MAX_RETRIES:
            return False
        self._stale_refusals += 1
        return True

    def _fail(self, error: LinkError, send: tuple[Message, ...] = ()) -> Step:
        self.state = State.FAILED
        self.error = error
        self.deadline = None
        return Step(send, None)

    def _retry(self, now: float, timeout: float, budget: int = MAX_RETRIES) -> Step:
        """Re-send the last packet(s), or give up after ``budget`` re-sends without progress."""
        if self.retries >= budget:
            return self._fail(LinkTimeout(self.what, self.sysid, self.retries + 1, now - self.started_at))
        self.retries += 1
        self.resent += len(self._last_sent)
        return self._arm(now, timeout, self._last_sent)

    def poll(self, now: float) -> Step:
        """Call at (or after) the deadline: handles the timeout, if it is due."""
        if self.done or self.deadline is None:
            return Step((), None)
        if now < self.deadline:
            return self._wait()
        return self._timeout(now)

    def _timeout(self, now: float) -> Step:
        raise NotImplementedError

    def _ack(self, result: int) -> Message:
        return mavlink.MAVLink_mission_ack_message(
            self.peer.target_system, self.peer.target_component, result, getattr(self, "mission_type", 0)
        )

    def cancel(self, now: float) -> Step:
        """Stop the transfer; tells the vehicle (MISSION_ACK OPERATION_CANCELLED) if it was under way."""
        if self.done:
            return Step((), None)
        busy = self.state not in (State.IDLE, State.COMMANDING, State.CLEARING)
        self.state = State.CANCELLED
        self.error = TransferCancelled(self.sysid, self.what)
        self.deadline = None
        return Step((self._ack(_CANCELLED),) if busy else (), None)


class MissionUpload(_Machine):
    """Upload ``items`` (validated first: ``InvalidMission`` before any packet) to one vehicle.

    Answers MISSION_REQUEST and MISSION_REQUEST_INT alike with MISSION_ITEM_INT; answers duplicated, late and
    reordered requests; ignores MISSION_ACK INVALID_SEQUENCE mid-transfer (ArduPilot sends it for an item it
    did not expect) and, before the first request, a late ACK ACCEPTED of an earlier upload; starts again when
    the vehicle says it is not receiving (it may have accepted the mission and its ACK was lost); re-sends COUNT
    while the autopilot says NO_SPACE during its first seconds; an ACK ACCEPTED after some but not all items
    were requested is a ``RemoteProtocolError``.
    """

    def __init__(
        self,
        items: Sequence[MissionItem],
        *,
        own_system: int,
        own_component: int,
        target_system: int,
        target_component: int,
        mission_type: int = 0,
        no_space_window_s: float = NO_SPACE_WINDOW_S,
    ) -> None:
        validate_mission(items, mission_type)
        super().__init__(_Peer(own_system, own_component, target_system, target_component), "mission upload")
        self.items = tuple(items)
        self.mission_type = mission_type
        self.no_space_window_s = no_space_window_s
        self.result: UploadResult | None = None
        self._requested = [False] * len(self.items)
        self._highest_requested = -1
        self._duplicates = 0
        self._first_no_space: float | None = None
        self._restarts = 0

    def _count(self) -> Message:
        return mavlink.MAVLink_mission_count_message(
            self.peer.target_system, self.peer.target_component, len(self.items), self.mission_type
        )

    def start(self, now: float) -> Step:
        """Send MISSION_COUNT."""
        if self.state is not State.IDLE:
            return Step((), self.deadline)
        self.started_at = now
        self.state = State.COUNTING
        return self._arm(now, HANDSHAKE_TIMEOUT_S, (self._count(),))

    def handle(self, message: Message, now: float) -> Step:
        """Feed one message (any message: what is not ours is ignored)."""
        state = self.state
        if state is not _SENDING and state is not _COUNTING:  # not started, or over
            return _new_step(Step, ((), self.deadline))
        msg_id = message.get_msgId()
        if msg_id not in (_REQUEST_INT, _REQUEST, _ACK, _COUNT) or not self.peer.accepts(message):
            return _new_step(Step, ((), self.deadline))
        if message.mission_type != self.mission_type:
            return self._wait()
        if msg_id == _ACK:
            return self._on_ack(message, now)
        if msg_id == _COUNT:  # the vehicle answers a late REQUEST_LIST: it left our upload; start it again
            return self._restart(now)
        return self._on_request(message.seq, now)

    def _restart(self, now: float) -> Step:
        """Send MISSION_COUNT again and wait for the vehicle to request from item 0."""
        self._restarts += 1
        self.state = State.COUNTING
        self.retries = 0
        self.resent += 1
        return self._arm(now, HANDSHAKE_TIMEOUT_S, (self._count(),))

    def _on_request(self, seq: int, now: float) -> Step:
        if not 0 <= seq < len(self.items):
            return self._fail(
                RemoteProtocolError(f"requested mission item {seq} of {len(self.items)}", self.sysid),
                (self._ack(_INVALID_SEQUENCE),),
            )
        self.state = _SENDING
        requested = self._requested
        if requested[seq]:
            self._duplicates += 1
        else:
            requested[seq] = True
        if seq > self._highest_requested:
            self._highest_requested = seq
        self.retries = 0  # the vehicle is working on it: a fresh retry budget
        # packed when requested, as a plain loop makes its message: a message per item held for the whole upload
        # (10 vehicles × 200 items: 6000 objects) would set off the garbage collector's full passes mid-transfer
        peer = self.peer
        send = self._last_sent = (packed_item(self.items[seq], peer.target_system, peer.target_component),)
        deadline = self.deadline = now + ITEM_TIMEOUT_S  # what _arm does, inline on this path
        return _new_step(Step, (send, deadline))

    def _on_ack(self, message: Message, now: float) -> Step:
        result = message.type
        if result == _ACCEPTED:
            if self.state is State.COUNTING and self.items:
                return self._wait()  # cannot answer a COUNT > 0: a late duplicate of an earlier upload's ACK
            if self._highest_requested == len(self.items) - 1:
                self.state = State.DONE
                self.deadline = None
                self.result = UploadResult(
                    self.sysid,
                    self.mission_type,
                    len(self.items),
                    extension_u32(message, _ACK_OPAQUE_ID_OFFSET),
                    self.resent,
                    self._duplicates,
                )
                return Step((), None)
            return self._fail(
                RemoteProtocolError(
                    f"accepted the mission after {self._highest_requested + 1} of {len(self.items)} items", self.sysid
                )
            )
        if result == _INVALID_SEQUENCE:
            return self._wait()  # ArduPilot: an item it did not ask for (a duplicate); it will re-request
        if result == _NO_SPACE and self.state is State.COUNTING:
            if self._first_no_space is None:
                self._first_no_space = now
            if now - self._first_no_space < self.no_space_window_s:
                self.deadline = now + NO_SPACE_RETRY_S
                self.retries = 0
                return self._wait()  # the deadline re-sends COUNT
        if self._stale(result):
            # the vehicle says it is not receiving: ArduPilot's MAV_MISSION_ERROR for an item re-sent after its final
            # ACK was lost (start again: it may hold our mission or none), or for a late duplicate of an item
            # sent before (pass over: it is requesting our items, or will answer our COUNT)
            return self._restart(now) if self.state is _SENDING and self.retries else self._wait()
        stage = "count" if self.state is State.COUNTING else "items"
        return self._fail(MissionRejected(result, self.sysid, stage, self.mission_type))

    def _timeout(self, now: float) -> Step:
        if self.state is State.COUNTING:
            return self._retry(now, HANDSHAKE_TIMEOUT_S, HANDSHAKE_RETRIES)
        if self.retries + 1 >= RESTART_AFTER and self._restarts < MAX_RETRIES:
            return self._restart(now)  # silent for a default timeout: the vehicle may have dropped the transfer
        return self._retry(now, ITEM_TIMEOUT_S, ITEM_RETRIES)


class MissionDownload(_Machine):
    """Download the vehicle's mission of ``mission_type`` (requests with MISSION_REQUEST_INT; takes
    MISSION_ITEM_INT or legacy MISSION_ITEM; ignores duplicated and out-of-order items)."""

    def __init__(
        self,
        *,
        own_system: int,
        own_component: int,
        target_system: int,
        target_component: int,
        mission_type: int = 0,
    ) -> None:
        super().__init__(_Peer(own_system, own_component, target_system, target_component), "mission download")
        self.mission_type = mission_type
        self.result: DownloadResult | None = None
        self._items: list[MissionItem] = []
        self._count = -1
        self._opaque_id = 0

    def start(self, now: float) -> Step:
        """Send MISSION_REQUEST_LIST."""
        if self.state is not State.IDLE:
            return Step((), self.deadline)
        self.started_at = now
        self.state = State.LISTING
        request = mavlink.MAVLink_mission_request_list_message(
            self.peer.target_system, self.peer.target_component, self.mission_type
        )
        return self._arm(now, HANDSHAKE_TIMEOUT_S, (request,))

    def _request(self, seq: int) -> Message:
        return mavlink.MAVLink_mission_request_int_message(
            self.peer.target_system, self.peer.target_component, seq, self.mission_type
        )

    def handle(self, message: Message, now: float) -> Step:
        """Feed one message (any message: what is not ours is ignored)."""
        if self.done or self.state is State.IDLE:
            return Step((), self.deadline)
        msg_id = message.get_msgId()
        if msg_id not in (_COUNT, _ITEM_INT, _ITEM, _ACK) or not self.peer.accepts(message):
            return self._wait()
        if message.mission_type != self.mission_type:
            return self._wait()
        if msg_id == _COUNT:
            if self.state is State.LISTING:
                self._count = message.count
                self._opaque_id = extension_u32(message, _COUNT_OPAQUE_ID_OFFSET)
                self.retries = 0
                if self._count == 0:
                    return self._finish()
                self.state = State.RECEIVING
                return self._arm(now, ITEM_TIMEOUT_S, (self._request(0),))
            if not self._items:  # a repeated COUNT: our first request was lost
                return self._arm(now, ITEM_TIMEOUT_S, (self._request(0),))
            return self._wait()
        if msg_id == _ACK:
            if message.type in (_ACCEPTED, _INVALID_SEQUENCE) or self._stale(message.type):
                return self._wait()  # late answers to an earlier upload: we only ask for items that exist
            return self._fail(MissionRejected(message.type, self.sysid, "download", self.mission_type))
        if self.state is not State.RECEIVING or message.seq != len(self._items):
            return self._wait()  # duplicated, late or reordered item
        self._items.append(item_from_message(message))
        self.retries = 0
        if len(self._items) == self._count:
            return self._finish()
        return self._arm(now, ITEM_TIMEOUT_S, (self._request(len(self._items)),))

    def _finish(self) -> Step:
        self.state = State.DONE
        self.deadline = None
        self.result = DownloadResult(self.sysid, self.mission_type, tuple(self._items), self._opaque_id, self.resent)
        return Step((self._ack(_ACCEPTED),), None)

    def _timeout(self, now: float) -> Step:
        if self.state is State.LISTING:
            return self._retry(now, HANDSHAKE_TIMEOUT_S, HANDSHAKE_RETRIES)
        return self._retry(now, ITEM_TIMEOUT_S, ITEM_RETRIES)


class MissionClear(_Machine):
    """Clear the vehicle's mission of ``mission_type`` (MISSION_CLEAR_ALL → MISSION_ACK)."""

    def __init__(
        self,
        *,
        own_system: int,
        own_component: int,
        target_system: int,
        target_component: int,
        mission_type: int = 0,
    ) -> None:
        super().__init__(_Peer(own_system, own_component, target_system, target_component), "mission clear")
        self.mission_type = mission_type

    def start(self, now: float) -> Step:
        """Send MISSION_CLEAR_ALL."""
        if self.state is not State.IDLE:
            return Step((), self.deadline)
        self.started_at = now
        self.state = State.CLEARING
        clear = mavlink.MAVLink_mission_clear_all_message(
            self.peer.target_system, self.peer.target_component, self.mission_type
        )
        return self._arm(now, HANDSHAKE_TIMEOUT_S, (clear,))

    def handle(self, message: Message, now: float) -> Step:
        """Feed one message (any message: what is not ours is ignored)."""
        if self.done or self.state is State.IDLE:
            return Step((), self.deadline)
        if message.get_msgId() != _ACK or not self.peer.accepts(message):
            return self._wait()
        if self.mission_type != mavlink.MAV_MISSION_TYPE_ALL and message.mission_type != self.mission_type:
            return self._wait()  # (the ACK of a clear of all types may name any type)
        if message.type == _ACCEPTED:
            self.state = State.DONE
            self.deadline = None
            return Step((), None)
        if self._stale(message.type):
            return self._wait()  # a late answer to an earlier upload; the deadline re-sends CLEAR_ALL
        return self._fail(MissionRejected(message.type, self.sysid, "clear", self.mission_type))

    def _timeout(self, now: float) -> Step:
        return self._retry(now, HANDSHAKE_TIMEOUT_S, HANDSHAKE_RETRIES)


class CommandTransfer(_Machine):
    """COMMAND_LONG ``command`` with up to 7 params; re-sent (confirmation + 1) until its COMMAND_ACK.

    MAV_RESULT_IN_PROGRESS extends the wait; ACCEPTED finishes with ``result`` = 0; any other result fails with
    ``CommandRejected``.
    """

    def __init__(
        self,
        command: int,
        params: Sequence[float],
        *,
        own_system: int,
        own_component: int,
        target_system: int,
        target_component: int,
    ) -> None:
        if len(params) > 7:
            raise InvalidCommand(command, f"COMMAND_LONG has 7 params, got {len(params)}")
        super().__init__(_Peer(own_system, own_component, target_system, target_component), f"command {command}")
        self.command = command
        self.params = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        self.result: int | None = None
        self.progress: int | None = None

    def _message(self) -> Message:
        return mavlink.MAVLink_command_long_message(
            self.peer.target_system, self.peer.target_component, self.command, self.retries, *self.params
        )

    def start(self, now: float) -> Step:
        if self.state is not State.IDLE:
            return Step((), self.deadline)
        self.started_at = now
        self.state = State.COMMANDING
        return self._arm(now, TIMEOUT_S, (self._message(),))

    def handle(self, message: Message, now: float) -> Step:
        if self.done or self.state is State.IDLE:
            return Step((), self.deadline)
        if message.get_msgId() != _COMMAND_ACK or message.command != self.command:
            return self._wait()
        if not self.peer.accepts(message):
            return self._wait()
        if message.result == mavlink.MAV_RESULT_IN_PROGRESS:
            self.progress = message.progress
            self.deadline = now + TIMEOUT_S * MAX_RETRIES
            return self._wait()
        if message.result == mavlink.MAV_RESULT_ACCEPTED:
            self.state = State.DONE
            self.deadline = None
            self.result = message.result
            return Step((), None)
        self.result = message.result
        return self._fail(CommandRejected(self.command, message.result, self.sysid))

    def _timeout(self, now: float) -> Step:
        if self.retries >= MAX_RETRIES:
            return self._fail(LinkTimeout(self.what, self.sysid, self.retries + 1, now - self.started_at))
        self.retries += 1
        self.resent += 1
        return self._arm(now, TIMEOUT_S, (self._message(),))
