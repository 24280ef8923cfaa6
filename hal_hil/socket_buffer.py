"""A deep kernel receive buffer for a SocketCAN bus, for the host and for hal-sim alike.

A process starved of CPU (under User-Mode Linux one guest CPU runs drives, host and candump)
falls behind, and the frames that come meanwhile wait in the socket's kernel buffer; with the
default (about 212 KB, some 200-270 frames) a stall of a few hundred ms overflows it and the
kernel drops frames without a word: for the host a lost TPDO is a stale position and a lost
EMCY an unseen fault; for a drive a lost controlword is a drive that never stops. The soak on
vcan measured 50-150 per thousand TPDOs lost at the host with the default and none with 8 MiB.
"""

from __future__ import annotations

import logging
import socket

import can

log = logging.getLogger(__name__)

RECEIVE_BUFFER_BYTES = 8 << 20  # about 10 s of a saturated 1 Mbit/s bus, in kernel buffers


def deepen_receive_buffer(bus: can.BusABC, size: int = RECEIVE_BUFFER_BYTES) -> int | None:
    """Ask for ``size`` bytes of receive buffer (SO_RCVBUFFORCE with CAP_NET_ADMIN, else as
    deep as net.core.rmem_max allows); return what the kernel granted, or None for a bus with
    no socket (the in-process bus, a vendor adapter)."""
    sock = getattr(bus, "socket", None)
    if sock is None or not hasattr(sock, "setsockopt"):
        return None
    for option in (getattr(socket, "SO_RCVBUFFORCE", 33), socket.SO_RCVBUF):
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, size)
            break
        except OSError:
            continue
    granted = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    log.debug("receive buffer %d bytes", granted)
    return granted
