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
import contextlib
import os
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

    def send(self, data: bytes, address: Address | None = None) -> None:
        raise NotImplementedError

    def peers(self) -> tuple[Address, ...]:
        """The peers ``send(data)`` reaches: those remembered (udpin) or the fixed peer; empty for serial."""
        return ()

    def remember(self, address: Address) -> None:
        """Add a peer that sent valid packets (udpin answers every such peer); others ignore it."""

    def forget(self, address: Address) -> None:
        """Stop sending to a peer ``remember`` added (udpin; others ignore it)."""

    def close(self) -> None:
        raise NotImplementedError


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, receiver: Receiver) -> None:
        self._receiver = receiver

    def datagram_received(self, data: bytes, addr: tuple[str | int, ...]) -> None:
        self._receiver.on_datagram(data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:
        pass  # ICMP port unreachable from a peer that went away: nothing to do

    def connection_lost(self, exc: Exception | None) -> None:
        self._receiver.on_closed(exc)


class _UdpTransport(Transport):
    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self._transport: asyncio.DatagramTransport | None = None
        self._peers: dict[Address, None] = {}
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
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(receiver), local_addr=(endpoint.host, endpoint.port)
                )
            else:
                family = socket.AF_INET6 if ":" in endpoint.host else socket.AF_INET
                local = "::" if family == socket.AF_INET6 else "0.0.0.0"
                if endpoint.host.startswith("127.") or endpoint.host in ("localhost", "::1"):
                    local = "::1" if family == socket.AF_INET6 else "127.0.0.1"
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(receiver), local_addr=(local, 0), family=family
                )
        except OSError as error:
            raise TransportError(f"{endpoint.kind}:{endpoint.host}:{endpoint.port}", str(error)) from error
        sock = transport.get_extra_info("socket")
        if sock is not None:  # a swarm's telemetry comes in bursts: more room than the default of about 200 KB
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RECEIVE_BUFFER_BYTES)
        self._transport = transport
        self.local_port = int(transport.get_extra_info("sockname")[1])

    def send(self, data: bytes, address: Address | None = None) -> None:
        transport = self._transport
        if transport is None or transport.is_closing():
            return
        targets = (address,) if address is not None else tuple(self._peers)
        for target in targets:
            try:
                transport.sendto(data, target)
                self.bytes_out += len(data)
            except OSError:
                self.send_errors += 1

    def peers(self) -> tuple[Address, ...]:
        return tuple(self._peers)

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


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
        self._loop.add_reader(fd, self._readable)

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
