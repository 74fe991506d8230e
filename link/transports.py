"""Transports from a URL: where the station's MAVLink bytes go and come from.

=============================  ======================================================================
``udpin:HOST:PORT``            bind a UDP socket (port 0: any free port, see ``local_port``); answers every
                               peer that sent it valid packets, so one socket serves a whole swarm
``udpout:HOST:PORT``           send UDP to a fixed peer (from an ephemeral local port)
``tcp:HOST:PORT``              connect to a TCP server (what SITL autopilots offer)
``serial:DEVICE:BAUD``         a serial port, e.g. ``serial:/dev/ttyUSB0:57600`` (telemetry radios), raw 8N1
=============================  ======================================================================

``udpin://…``-style spellings are accepted too. A transport hands what it receives to a ``Receiver``:
datagrams with their source address, stream bytes as they come.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import os
import select
import socket
from dataclasses import dataclass
from typing import Protocol

from link.errors import TransportError

__all__ = ["Address", "Endpoint", "Receiver", "Transport", "open_transport", "parse_url"]

Address = tuple[str, int]

#: receive buffer asked for each UDP socket, bytes (the kernel may cap it at net.core.rmem_max)
UDP_RECEIVE_BUFFER_BYTES = 4 << 20


class Receiver(Protocol):
    """Where a transport delivers what it receives."""

    def on_datagram(self, data: bytes, address: Address) -> None: ...

    def on_stream(self, data: bytes) -> None: ...

    def on_closed(self, error: Exception | None) -> None: ...


@dataclass(frozen=True)
class Endpoint:
    """A parsed transport URL: ``kind`` in udpin, udpout, tcp, serial; ``host``/``port`` or ``device``/``baud``."""

    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0


def parse_url(url: str) -> Endpoint:
    """Parse a transport URL (see the module docstring); ``TransportError`` says what is wrong.

    >>> parse_url("udpin:127.0.0.1:0")
    Endpoint(kind='udpin', host='127.0.0.1', port=0, device='', baud=0)
    >>> parse_url("serial:/dev/ttyUSB0:57600").baud
    57600
    """
    kind, sep, rest = url.partition(":")
    if not sep:
        raise TransportError(url, "expected KIND:…, KIND one of udpin, udpout, tcp, serial")
    rest = rest.removeprefix("//")
    kind = kind.lower()
    if kind == "serial":
        device, sep, baud_text = rest.rpartition(":")
        if not sep or not device:
            raise TransportError(url, "expected serial:DEVICE:BAUD, e.g. serial:/dev/ttyUSB0:57600")
        if not baud_text.isdigit() or _baud_constant(int(baud_text)) is None:
            raise TransportError(url, f"expected a standard baud rate, got {baud_text!r}")
        return Endpoint("serial", device=device, baud=int(baud_text))
    if kind not in ("udpin", "udpout", "tcp"):
        raise TransportError(url, f"unknown transport {kind!r}: expected udpin, udpout, tcp or serial")
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host:
        raise TransportError(url, f"expected {kind}:HOST:PORT")
    host = host.strip("[]")
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise TransportError(url, f"expected a port number in 0..65535, got {port_text!r}")
    port = int(port_text)
    if port == 0 and kind != "udpin":
        raise TransportError(url, f"{kind} needs the peer's port, got 0")
    return Endpoint(kind, host=host, port=port)


class Transport:
    """An open transport. ``send(data, address)``: ``address`` None means the default peer(s) (for ``udpin``:
    every peer heard so far)."""

    datagram = True

    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint
        self.local_port: int | None = None
        self.bytes_out = 0
        self.send_errors = 0
        #: False while reading is paused (:meth:`pause_reading`)
        self.reading = True

    def send(self, data: bytes, address: Address | None = None) -> None:
        raise NotImplementedError

    def peers(self) -> tuple[Address, ...]:
        """The peers ``send(data)`` reaches: those remembered (udpin) or the fixed peer; empty for serial."""
        return ()

    def remember(self, address: Address) -> None:
        """Add a peer that sent valid packets (udpin answers every such peer); others ignore it."""

    def forget(self, address: Address) -> None:
        """Stop sending to a peer ``remember`` added (udpin; others ignore it)."""

    def pause_reading(self) -> None:
        """Take nothing in until :meth:`resume_reading`: what arrives meanwhile waits in the system's buffers and
        is read, in order, once reading resumes."""
        if self.reading:
            self.reading = False
            self._watch_input(False)

    def resume_reading(self) -> None:
        """Take in again what arrives (and what waited while reading was paused)."""
        if not self.reading:
            self.reading = True
            self._watch_input(True)

    def _watch_input(self, on: bool) -> None:
        """Start (``on``) or stop the event loop's reading of this transport."""
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class _UdpTransport(Transport):
    """A UDP socket read and written by the event loop directly (``add_reader``), not by an asyncio transport.

    asyncio's datagram transport reads each datagram into a fresh 256 KiB buffer (an ``mmap`` and ``munmap`` of
    its own per datagram: about 60 µs, more than decoding it) and goes back to the selector after every one.
    Here each wake-up reads up to ``READ_BATCH`` datagrams into one preallocated buffer; sends go straight to the
    socket, and only what it refuses for lack of room waits (``MAX_BACKLOG_BYTES`` at most, beyond that dropped
    and counted in ``send_errors``, as are sends the system rejects) until it is writable again.
    """

    #: datagrams read per wake-up at most (then the loop runs its other callbacks and timers)
    READ_BATCH = 64
    #: bytes kept waiting for room in the socket's send buffer at most
    MAX_BACKLOG_BYTES = 1 << 20

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self._sock: socket.socket | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._receiver: Receiver | None = None
        self._buffer = bytearray(65536)  # the largest UDP datagram fits: none is ever cut
        self._view = memoryview(self._buffer)
        self._backlog: collections.deque[tuple[bytes, Address]] = collections.deque()
        self._backlog_bytes = 0
        self._peers: dict[Address, None] = {}
        self._pending: select.poll | None = None  # polls the socket without waiting: is another datagram there?
        if endpoint.kind == "udpout":
            self._peers[(endpoint.host, endpoint.port)] = None

    def remember(self, address: Address) -> None:
        if self.endpoint.kind == "udpin" and address not in self._peers:  # udpout has its one peer
            self._peers[address] = None

    def forget(self, address: Address) -> None:
        if self.endpoint.kind == "udpin":
            self._peers.pop(address, None)

    async def open(self, receiver: Receiver) -> None:
        loop = asyncio.get_running_loop()
        endpoint = self.endpoint
        try:
            if endpoint.kind == "udpin":
                sock = await _bound_udp_socket(loop, endpoint.host, endpoint.port)
            else:
                family = socket.AF_INET6 if ":" in endpoint.host else socket.AF_INET
                local = "::" if family == socket.AF_INET6 else "0.0.0.0"
                if endpoint.host.startswith("127.") or endpoint.host in ("localhost", "::1"):
                    local = "::1" if family == socket.AF_INET6 else "127.0.0.1"
                sock = await _bound_udp_socket(loop, local, 0, family)
        except OSError as error:
            raise TransportError(f"{endpoint.kind}:{endpoint.host}:{endpoint.port}", str(error)) from error
        # a swarm's telemetry comes in bursts: more room than the default of about 200 KB
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RECEIVE_BUFFER_BYTES)
        self._sock, self._loop, self._receiver = sock, loop, receiver
        self.local_port = int(sock.getsockname()[1])
        if hasattr(select, "poll"):  # (not on Windows: there a wake-up ends with a read that finds nothing)
            self._pending = select.poll()
            self._pending.register(sock.fileno(), select.POLLIN)
        if self.reading:
            loop.add_reader(sock.fileno(), self._readable)

    def _watch_input(self, on: bool) -> None:
        if self._sock is not None and self._loop is not None:
            if on:
                self._loop.add_reader(self._sock.fileno(), self._readable)
            else:
                self._loop.remove_reader(self._sock.fileno())

    def _readable(self) -> None:
        sock, receiver = self._sock, self._receiver
        if sock is None or receiver is None:
            return
        buffer, view, pending = self._buffer, self._view, self._pending
        for _ in range(self.READ_BATCH):
            try:
                size, addr = sock.recvfrom_into(buffer)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. an ICMP error for an earlier send: nothing to read, nothing to do
                return
            # (host, port) as is for IPv4; IPv6's (host, port, flow, scope) cut to the pair
            receiver.on_datagram(bytes(view[:size]), addr if len(addr) == 2 else (addr[0], addr[1]))
            if self._sock is None:  # the receiver closed the link
                return
            if pending is not None and not pending.poll(0):  # nothing more now: no read that fails (≈ 3 µs)
                return

    def send(self, data: bytes, address: Address | None = None) -> None:
        sock = self._sock
        if sock is None:
            return
        for target in (address,) if address is not None else tuple(self._peers):
            if self._backlog:  # keep the order: behind what already waits
                self._keep(data, target)
                continue
            try:
                sock.sendto(data, target)
            except (BlockingIOError, InterruptedError):
                self._keep(data, target)
                if self._loop is not None:
                    self._loop.add_writer(sock.fileno(), self._writable)
            except OSError:
                self.send_errors += 1
            else:
                self.bytes_out += len(data)

    def _keep(self, data: bytes, target: Address) -> None:
        if self._backlog_bytes + len(data) > self.MAX_BACKLOG_BYTES:
            self.send_errors += 1
            return
        self._backlog.append((data, target))
        self._backlog_bytes += len(data)

    def _writable(self) -> None:
        sock, backlog = self._sock, self._backlog
        while sock is not None and backlog:
            data, target = backlog[0]
            try:
                sock.sendto(data, target)
                self.bytes_out += len(data)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.send_errors += 1
            backlog.popleft()
            self._backlog_bytes -= len(data)
        if sock is not None and self._loop is not None:
            self._loop.remove_writer(sock.fileno())

    def peers(self) -> tuple[Address, ...]:
        return tuple(self._peers)

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is None:
            return
        receiver, self._receiver = self._receiver, None
        self._pending = None
        if self._loop is not None:
            self._loop.remove_reader(sock.fileno())
            self._loop.remove_writer(sock.fileno())
            if receiver is not None:  # as an asyncio transport tells its protocol
                self._loop.call_soon(receiver.on_closed, None)
        self._backlog.clear()
        self._backlog_bytes = 0
        sock.close()


async def _bound_udp_socket(loop: asyncio.AbstractEventLoop, host: str, port: int, family: int = 0) -> socket.socket:
    """A non-blocking UDP socket bound to (``host``, ``port``): the first address of the name that binds, as
    ``loop.create_datagram_endpoint`` does; the last error if none does."""
    infos = await loop.getaddrinfo(host, port, family=family, type=socket.SOCK_DGRAM)
    error: OSError = OSError(f"no address for {host!r}")
    for sock_family, kind, proto, _, address in infos:
        sock = socket.socket(sock_family, kind, proto)
        try:
            sock.setblocking(False)
            sock.bind(address)
        except OSError as failure:
            sock.close()
            error = failure
            continue
        return sock
    raise error


class _StreamProtocol(asyncio.Protocol):
    def __init__(self, receiver: Receiver) -> None:
        self._receiver = receiver

    def data_received(self, data: bytes) -> None:
        self._receiver.on_stream(data)

    def connection_lost(self, exc: Exception | None) -> None:
        self._receiver.on_closed(exc)


class _TcpTransport(Transport):
    datagram = False

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self._transport: asyncio.Transport | None = None

    async def open(self, receiver: Receiver) -> None:
        loop = asyncio.get_running_loop()
        try:
            transport, _ = await loop.create_connection(
                lambda: _StreamProtocol(receiver), self.endpoint.host, self.endpoint.port
            )
        except OSError as error:
            raise TransportError(f"tcp:{self.endpoint.host}:{self.endpoint.port}", str(error)) from error
        sock = transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._transport = transport
        self.local_port = int(transport.get_extra_info("sockname")[1])
        if not self.reading:
            transport.pause_reading()

    def _watch_input(self, on: bool) -> None:
        if self._transport is not None and not self._transport.is_closing():
            if on:
                self._transport.resume_reading()
            else:
                self._transport.pause_reading()

    def send(self, data: bytes, address: Address | None = None) -> None:
        if self._transport is not None and not self._transport.is_closing():
            self._transport.write(data)
            self.bytes_out += len(data)

    def peers(self) -> tuple[Address, ...]:
        return ((self.endpoint.host, self.endpoint.port),)

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


def _baud_constant(baud: int) -> int | None:
    import termios

    value = getattr(termios, f"B{baud}", None)
    return value if isinstance(value, int) else None


class _SerialTransport(Transport):
    """A raw 8N1 serial port driven by the event loop (no extra package: termios and a non-blocking fd)."""

    datagram = False

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self._fd: int | None = None
        self._out = bytearray()
        self._receiver: Receiver | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    async def open(self, receiver: Receiver) -> None:
        import termios
        import tty

        url = f"serial:{self.endpoint.device}:{self.endpoint.baud}"
        try:
            fd = os.open(self.endpoint.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as error:
            raise TransportError(url, str(error)) from error
        try:
            tty.setraw(fd)
            attrs = termios.tcgetattr(fd)
            speed = _baud_constant(self.endpoint.baud)
            attrs[4] = attrs[5] = speed  # ispeed, ospeed
            attrs[2] = (attrs[2] | termios.CLOCAL | termios.CREAD) & ~termios.CRTSCTS
            termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except termios.error as error:
            os.close(fd)
            raise TransportError(url, f"not a serial port: {error}") from error
        self._fd = fd
        self._receiver = receiver
        self._loop = asyncio.get_running_loop()
        if self.reading:
            self._loop.add_reader(fd, self._readable)

    def _watch_input(self, on: bool) -> None:
        if self._fd is not None and self._loop is not None:
            if on:
                self._loop.add_reader(self._fd, self._readable)
            else:
                self._loop.remove_reader(self._fd)

    def _readable(self) -> None:
        if self._fd is None or self._receiver is None:
            return
        try:
            data = os.read(self._fd, 65536)
        except BlockingIOError:
            return
        except OSError as error:
            self._shutdown(error)
            return
        if not data:
            self._shutdown(None)
            return
        self._receiver.on_stream(data)

    def _writable(self) -> None:
        if self._fd is None:
            return
        try:
            written = os.write(self._fd, self._out)
        except BlockingIOError:
            return
        except OSError as error:
            self._shutdown(error)
            return
        del self._out[:written]
        if not self._out and self._loop is not None:
            self._loop.remove_writer(self._fd)

    def send(self, data: bytes, address: Address | None = None) -> None:
        if self._fd is None or self._loop is None:
            return
        pending = bool(self._out)
        self._out += data
        self.bytes_out += len(data)
        if not pending:
            self._writable()
            if self._out and self._fd is not None:
                self._loop.add_writer(self._fd, self._writable)

    def _shutdown(self, error: Exception | None) -> None:
        receiver = self._receiver
        self.close()
        if receiver is not None:
            receiver.on_closed(error)

    def close(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        if self._loop is not None:
            self._loop.remove_reader(fd)
            self._loop.remove_writer(fd)
        os.close(fd)
        self._receiver = None


async def open_transport(url: str, receiver: Receiver) -> Transport:
    """Open the transport ``url`` and start delivering to ``receiver``."""
    endpoint = parse_url(url)
    transport: _UdpTransport | _TcpTransport | _SerialTransport
    if endpoint.kind in ("udpin", "udpout"):
        transport = _UdpTransport(endpoint)
    elif endpoint.kind == "tcp":
        transport = _TcpTransport(endpoint)
    else:
        transport = _SerialTransport(endpoint)
    await transport.open(receiver)
    return transport
