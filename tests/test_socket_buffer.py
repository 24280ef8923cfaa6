"""The deep SocketCAN receive buffer the host, hal-sim and the test kit all ask for
(hal_hil/socket_buffer.py): the soak lost 50-150 per thousand TPDOs at the host with the
kernel's default, none with 8 MiB."""

from __future__ import annotations

import socket
from types import SimpleNamespace

import can

from hal_hil.socket_buffer import RECEIVE_BUFFER_BYTES, deepen_receive_buffer

FORCE = getattr(socket, "SO_RCVBUFFORCE", 33)


class FakeSocket:
    def __init__(self, refuse: set[int]) -> None:
        self.refuse, self.calls, self.size = refuse, [], 212992

    def setsockopt(self, level: int, option: int, value: int) -> None:
        self.calls.append((level, option, value))
        if option in self.refuse:
            raise PermissionError("no CAP_NET_ADMIN")
        self.size = 2 * value  # as Linux does

    def getsockopt(self, level: int, option: int) -> int:
        return self.size


def test_it_forces_8_mib_where_it_may():
    sock = FakeSocket(refuse=set())
    assert RECEIVE_BUFFER_BYTES == 8 * 1024 * 1024
    assert deepen_receive_buffer(SimpleNamespace(socket=sock)) == 16 << 20
    assert sock.calls == [(socket.SOL_SOCKET, FORCE, 8 << 20)]


def test_without_the_capability_it_asks_for_as_much_as_rmem_max_allows():
    sock = FakeSocket(refuse={FORCE})
    assert deepen_receive_buffer(SimpleNamespace(socket=sock)) == 16 << 20
    assert sock.calls == [(socket.SOL_SOCKET, FORCE, 8 << 20),
                          (socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)]


def test_a_refusal_of_both_keeps_the_default_and_says_what_it_is():
    sock = FakeSocket(refuse={FORCE, socket.SO_RCVBUF})
    assert deepen_receive_buffer(SimpleNamespace(socket=sock)) == 212992


def test_a_bus_without_a_socket_is_left_alone():
    bus = can.Bus(interface="inproc", channel="socket-buffer-test")
    try:
        assert deepen_receive_buffer(bus) is None
    finally:
        bus.shutdown()
    assert deepen_receive_buffer(SimpleNamespace(socket=None)) is None


def test_a_real_kernel_socket_ends_at_least_as_deep_as_it_was():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        before = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        granted = deepen_receive_buffer(SimpleNamespace(socket=sock))
        assert granted == sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) >= before
