"""The one candump -L writer: exact can-utils lines, whole lines when several threads write
(a real bus's receive thread and the senders), read back by python-can."""

from __future__ import annotations

import re
import threading

import can

from hal_hil.candump import CandumpWriter, candump_text

LINE = re.compile(r"^\(\d{10}\.\d{6}\) vcan0 [0-9A-F]{3}#[0-9A-F]*$")


def test_exact_candump_lines():
    assert candump_text(1_500_000, 0x080, b"") == "(0000000001.500000) vcan0 080#"
    assert candump_text(12, 0x601, bytes.fromhex("4000100000000000")) == \
        "(0000000000.000012) vcan0 601#4000100000000000"
    assert candump_text(0, 0x12345, b"\x01", extended=True) == \
        "(0000000000.000000) vcan0 00012345#01"


def test_whole_lines_from_several_threads(tmp_path):
    path = tmp_path / "c.log"
    w = CandumpWriter(path)

    def burst(k: int) -> None:
        for i in range(3000):
            w(can.Message(timestamp=1.7e9 + i * 1e-4, arbitration_id=0x180 + k,
                          data=bytes([k, i & 0xFF] * 4), is_extended_id=False))

    threads = [threading.Thread(target=burst, args=(k,)) for k in range(1, 5)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    w.close()
    lines = path.read_text().splitlines()
    assert len(lines) == 12000 and all(LINE.match(x) for x in lines)
    assert len(list(can.CanutilsLogReader(str(path)))) == 12000


def test_error_frames_are_written_as_candump_writes_them():
    import can

    from hal_hil.candump import candump_line

    # python-can's socketcan: the class bits without CAN_ERR_FLAG (here CAN_ERR_PROT | BUSERROR)
    msg = can.Message(timestamp=1.5, arbitration_id=0x88, is_error_frame=True,
                      data=bytes([0, 0, 0x80, 0x19, 0, 0, 0x08, 0]), is_extended_id=False)
    assert candump_line(msg, "can0") == "(0000000001.500000) can0 20000088#0000801900000800"
    msg.arbitration_id = 0x20000088  # the in-process bus's monitors: the flag already in
    assert candump_line(msg, "can0").endswith(" 20000088#0000801900000800")
