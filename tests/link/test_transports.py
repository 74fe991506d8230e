"""Transports from URLs: parsing, TCP and serial (a real pseudo-terminal) streams, udpout; the public API."""

from __future__ import annotations

import asyncio
import os
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import GroundLink, TransportError, parse_url

pytestmark = pytest.mark.timeout(60)


def _telemetry_bytes(sysid: int) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    out = b""
    for message in (
        mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3),
        mavlink.MAVLink_global_position_int_message(5, 100000000, 200000000, 1000, 2000, 0, 0, 0, 0),
        mavlink.MAVLink_named_value_float_message(5, b"demand.1", 2.5),
    ):
        out += message.pack(mav)
        mav.seq += 1
    return out


@pytest.mark.parametrize(
    ("url", "kind", "host", "port"),
    [
        ("udpin:0.0.0.0:14550", "udpin", "0.0.0.0", 14550),
        ("udpin://127.0.0.1:0", "udpin", "127.0.0.1", 0),
        ("udpout:10.0.0.2:14555", "udpout", "10.0.0.2", 14555),
        ("tcp:127.0.0.1:5760", "tcp", "127.0.0.1", 5760),
        ("udpin:[::1]:0", "udpin", "::1", 0),
    ],
)
def test_urls_parse(url: str, kind: str, host: str, port: int) -> None:
    endpoint = parse_url(url)
    assert (endpoint.kind, endpoint.host, endpoint.port) == (kind, host, port)


def test_serial_url_parses_device_and_baud() -> None:
    endpoint = parse_url("serial:/dev/ttyUSB0:57600")
    assert (endpoint.kind, endpoint.device, endpoint.baud) == ("serial", "/dev/ttyUSB0", 57600)


@pytest.mark.parametrize(
    ("url", "says"),
    [
        ("14550", "KIND"),
        ("carrier-pigeon:1:2", "unknown transport"),
        ("udpin:127.0.0.1", "HOST:PORT"),
        ("udpin:127.0.0.1:99999", "port number"),
        ("tcp:127.0.0.1:0", "peer's port"),
        ("serial:/dev/ttyUSB0:12345", "baud"),
        ("serial:57600", "DEVICE:BAUD"),
    ],
)
def test_bad_urls_say_what_is_wrong(url: str, says: str) -> None:
    with pytest.raises(TransportError, match=says) as caught:
        parse_url(url)
    assert caught.value.url == url


async def test_an_unopenable_endpoint_is_a_transport_error() -> None:
    with pytest.raises(TransportError):
        async with GroundLink("serial:/nonexistent/tty:57600"):
            pass


async def test_tcp_transport_parses_packets_split_across_reads(wait_until: Any) -> None:
    got_from_station = bytearray()

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        data = _telemetry_bytes(4)
        for i in range(0, len(data), 7):  # a stream cut at arbitrary places
            writer.write(data[i : i + 7])
            await writer.drain()
            await asyncio.sleep(0.001)
        got_from_station.extend(await reader.read(1000))
        writer.close()

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    async with server, GroundLink(f"tcp:127.0.0.1:{port}") as gl:
        await gl.wait_vehicle(4, 5)
        await wait_until(lambda: "demand.1" in gl.telemetry(4).named_values)
        assert gl.telemetry(4).lat_deg == pytest.approx(10.0) and gl.telemetry(4).autopilot == 12
        await wait_until(lambda: len(got_from_station) > 0)
        parser = mavlink.MAVLink(None)
        assert parser.parse_buffer(bytes(got_from_station))[0].get_type() == "HEARTBEAT"
        await wait_until(lambda: not gl.telemetry(4).connected)  # the server hung up: the vehicle is lost


async def test_serial_transport_over_a_pseudo_terminal(wait_until: Any) -> None:
    master, slave = os.openpty()
    try:
        async with GroundLink(f"serial:{os.ttyname(slave)}:57600") as gl:
            os.write(master, _telemetry_bytes(6))
            await gl.wait_vehicle(6, 5)
            await wait_until(lambda: "demand.1" in gl.telemetry(6).named_values)
            assert gl.telemetry(6).rel_alt_m == pytest.approx(2.0)
            # the station's heartbeat goes out on the serial line
            loop = asyncio.get_running_loop()
            os.set_blocking(master, False)
            received = bytearray()
            end = loop.time() + 3
            while loop.time() < end and not received:
                try:
                    received += os.read(master, 1000)
                except BlockingIOError:
                    await asyncio.sleep(0.05)
            parsed = mavlink.MAVLink(None).parse_buffer(bytes(received)) or []
            assert parsed and parsed[0].get_type() == "HEARTBEAT" and parsed[0].type == mavlink.MAV_TYPE_GCS
    finally:
        os.close(master)
        os.close(slave)


async def test_udpout_sends_to_its_peer_from_the_start(udp_peer: Any, wait_until: Any) -> None:
    loop = asyncio.get_running_loop()
    received: list[bytes] = []

    class Sink(asyncio.DatagramProtocol):
        def datagram_received(self, data: bytes, addr: Any) -> None:
            received.append(data)

    transport, _ = await loop.create_datagram_endpoint(Sink, local_addr=("127.0.0.1", 0))
    port = transport.get_extra_info("sockname")[1]
    try:
        async with GroundLink(f"udpout:127.0.0.1:{port}") as gl:
            assert gl.local_port
            await wait_until(lambda: bool(received))
            assert mavlink.MAVLink(None).parse_buffer(received[0])[0].get_type() == "HEARTBEAT"
    finally:
        transport.close()



class _Recorder:
    """A transport's receiver that keeps what it is given."""

    def __init__(self) -> None:
        self.datagrams: list[tuple[bytes, tuple[str, int]]] = []
        self.closed: list[Exception | None] = []

    def on_datagram(self, data: bytes, address: tuple[str, int]) -> None:
        self.datagrams.append((data, address))

    def on_stream(self, data: bytes) -> None:  # pragma: no cover - a UDP transport gives datagrams
        raise AssertionError("a stream from a UDP transport")

    def on_closed(self, error: Exception | None) -> None:
        self.closed.append(error)


async def test_udpin_takes_bursts_in_order_and_the_largest_datagram_whole(wait_until: Any) -> None:
    """More datagrams than one wake-up reads (``READ_BATCH``), of every size up to the largest UDP payload:
    each arrives whole, in order, with its source; closing tells the receiver, as an asyncio transport does."""
    import socket

    from link.transports import open_transport

    receiver = _Recorder()
    transport = await open_transport("udpin:127.0.0.1:0", receiver)
    sizes = [1, 2, 280, 1500, 9000, 65507, *range(3, 3 + 2 * type(transport).READ_BATCH)]
    sent = [bytes([i % 256]) * size for i, size in enumerate(sizes)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        sender.bind(("127.0.0.1", 0))
        for data in sent:
            sender.sendto(data, ("127.0.0.1", transport.local_port))
        await wait_until(lambda: len(receiver.datagrams) == len(sent))
        assert [d for d, _ in receiver.datagrams] == sent
        assert {a for _, a in receiver.datagrams} == {sender.getsockname()}
    transport.close()
    await wait_until(lambda: receiver.closed == [None])
    transport.send(b"after close")  # ignored, as before
    assert transport.bytes_out == 0


async def test_a_paused_udpin_link_takes_nothing_in_until_it_resumes_then_all_in_order(wait_until: Any) -> None:
    import socket

    async with GroundLink("udpin:127.0.0.1:0") as gl:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:
            vehicle.bind(("127.0.0.1", 0))
            gl.pause_reading()
            for sysid in (7, 8, 9):
                vehicle.sendto(_telemetry_bytes(sysid), ("127.0.0.1", gl.local_port))
            await asyncio.sleep(0.2)
            assert gl.vehicles() == {} and gl.stats().packets_in == 0
            gl.pause_reading()  # (twice is once)
            gl.resume_reading()
            await wait_until(lambda: len(gl.vehicles()) == 3)
            assert gl.stats().packets_in == 9 and gl.telemetry(9).named_values["demand.1"].value == 2.5


async def test_a_paused_tcp_link_takes_nothing_in_until_it_resumes(wait_until: Any) -> None:
    sent = asyncio.Event()

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        writer.write(_telemetry_bytes(4))
        await writer.drain()
        sent.set()
        await reader.read(1)  # until the station hangs up

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    async with server, GroundLink(f"tcp:127.0.0.1:{port}") as gl:
        gl.pause_reading()
        await sent.wait()
        await asyncio.sleep(0.2)
        assert gl.vehicles() == {}
        gl.resume_reading()
        await wait_until(lambda: 4 in gl.vehicles() and "demand.1" in gl.telemetry(4).named_values)


async def test_udp_sends_wait_in_order_while_the_socket_has_no_room_and_are_bounded() -> None:
    """A socket that refuses sends for lack of room (EAGAIN): they wait, in order, until it is writable; what
    would pass ``MAX_BACKLOG_BYTES`` is dropped and counted, as are sends the system rejects."""
    from link.transports import Endpoint, _UdpTransport

    class FullSocket:
        def __init__(self) -> None:
            self.room = False
            self.sent: list[tuple[bytes, Any]] = []

        def sendto(self, data: bytes, target: Any) -> None:
            if target == ("10.9.9.9", 1):
                raise OSError("network unreachable")
            if not self.room:
                raise BlockingIOError
            self.sent.append((data, target))

        def fileno(self) -> int:
            return 99

    class Loop:
        def __init__(self) -> None:
            self.writers: dict[int, Any] = {}

        def add_writer(self, fd: int, callback: Any) -> None:
            self.writers[fd] = callback

        def remove_writer(self, fd: int) -> None:
            self.writers.pop(fd, None)

    transport = _UdpTransport(Endpoint("udpin", "127.0.0.1", 0))
    sock, loop = FullSocket(), Loop()
    transport._sock, transport._loop = sock, loop  # type: ignore[assignment]
    transport.MAX_BACKLOG_BYTES = 10
    transport.send(b"aaaa", ("127.0.0.1", 5))
    transport.send(b"bbbb", ("127.0.0.1", 6))
    transport.send(b"cccc", ("127.0.0.1", 7))  # 12 bytes would wait: dropped
    assert sock.sent == [] and transport.send_errors == 1 and 99 in loop.writers
    sock.room = True
    transport.send(b"dd", ("127.0.0.1", 8))  # room now, but behind what waits
    assert sock.sent == []
    loop.writers[99]()
    assert sock.sent == [(b"aaaa", ("127.0.0.1", 5)), (b"bbbb", ("127.0.0.1", 6)), (b"dd", ("127.0.0.1", 8))]
    assert 99 not in loop.writers and transport.bytes_out == 10
    transport.send(b"e", ("10.9.9.9", 1))
    assert transport.send_errors == 2 and transport.bytes_out == 10
