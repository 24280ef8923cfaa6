"""``hal-hil decode``: candump logs read back as CANopen (hal_hil/decode, docs/decode.md).

Hand-written lines for each kind of frame (expected texts written out in full), and the logs
the embedded system writes, cross-checked against an independent unpacking of their bytes.
"""

from __future__ import annotations

import contextlib
import gzip
import io
import json
import re
import struct
from pathlib import Path

import can
import pytest

from hal_hil.cli import EXAMPLE
from hal_hil.cli import main as hal_hil_main
from hal_hil.decode import (
    DEFAULT_EDS,
    PROFILE_EDS,
    Decoder,
    EdsError,
    decode_file,
    decode_frames,
    decode_lines,
    read_log,
)
from hal_hil.decode.cli import main as decode_main
from hal_hil.decode.eds import eds_from_rack_config, eds_from_robot_config, parse_eds_option
from hal_hil.decode.tables import abort_meaning, emcy_meaning

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def lines(*frames: str) -> list[str]:
    """candump -L lines, 1 ms apart, from ``ID#DATA`` strings."""
    return [f"({(i + 1) / 1000:.6f}) vcan0 {f}\n" for i, f in enumerate(frames)]


def texts(frames: list[str], kinds: tuple[str, ...] = (), **kw) -> list[str]:
    return [e.text for e in decode_lines(frames, **kw) if not kinds or e.kind in kinds]


def shown(out: str) -> list[str]:
    """The texts of ``hal-hil decode`` output lines (after line, timestamp and COB-ID)."""
    return [re.fullmatch(r" *\d+ \([\d.]+\) +[0-9A-F]+  (.*)", x).group(1)
            for x in out.splitlines()]


# ---- NMT, heartbeat, SYNC, EMCY, other ----------------------------------------------------
def test_nmt_heartbeat_sync_and_emcy_are_named():
    got = texts(lines("000#8200", "000#0103", "000#8000", "000#0200", "000#8103",
                      "703#00", "703#7F", "703#05", "703#04", "080#", "080#05", "080#0102",
                      "083#1186210000000000", "083#0000000000000000", "083#10FF810000000000",
                      "083#3081110000000000", "083#2043090102030405"))
    assert got == [
        "NMT reset communication: all nodes", "NMT start: node 3",
        "NMT enter pre-operational: all nodes", "NMT stop: all nodes", "NMT reset node: node 3",
        "boot-up node 3", "heartbeat node 3: pre-operational", "heartbeat node 3: operational",
        "heartbeat node 3: stopped",
        "SYNC", "SYNC counter 5", "SYNC with 2 data bytes (0 or 1 expected)",
        "EMCY node 3: 0x8611 following error, error register 0x21 (generic, device profile)",
        "EMCY node 3: error reset (no error), error register 0x00",
        "EMCY node 3: 0xFF10 SYNC lost (manufacturer-specific, hal-hil drive), error register "
        "0x81 (generic, manufacturer)",
        "EMCY node 3: 0x8130 life guard error or heartbeat error, error register 0x11 "
        "(generic, communication)",
        "EMCY node 3: 0x4320 drive temperature (class 0x4300), error register 0x09 (generic, "
        "temperature), manufacturer data 01 02 03 04 05",
    ]


def test_event_fields_node_and_kind():
    evs = list(decode_lines(lines("000#0100", "080#07", "705#7F", "085#1186210000000000")))
    assert [(e.line, e.kind, e.node, e.can_id) for e in evs] == [
        (1, "nmt", 0, 0x000), (2, "sync", None, 0x080), (3, "heartbeat", 5, 0x705),
        (4, "emcy", 5, 0x085)]
    assert evs[0].fields == {"command": 1, "command_name": "start", "target": 0}
    assert evs[1].fields == {"counter": 7} and evs[1].timestamp == pytest.approx(0.002)
    assert evs[3].fields["code"] == 0x8611 and evs[3].fields["register_bits"] == [
        "generic", "device profile"]


def test_other_frames_time_lss_remote_error_and_29_bit():
    got = texts(lines("100#E8030000B20F", "7E5#4C00000000000000", "703#R", "181#R",
                      "20000080#0000000000000000", "12345678#0102", "0FF#AA"))
    assert got == ["TIME 1995-01-01T00:00:01.000+00:00",
                   "LSS master request: command 0x4C 8 bytes [4C 00 00 00 00 00 00 00]",
                   "node guarding request node 3", "TPDO1 node 1: remote request",
                   "error frame 0 bytes", "29-bit frame 0x12345678: 2 bytes [01 02]",
                   "EMCY node 127: 1 data bytes (8 expected)"]


def test_tables_name_codes():
    assert abort_meaning(0x06040041) == "object cannot be mapped to the PDO"
    assert abort_meaning(0x12345678) == "unknown abort code"
    assert emcy_meaning(0x8120) == "CAN in error passive mode"
    assert emcy_meaning(0x8140) == "recovered from bus off"
    assert emcy_meaning(0x2399) == "current, device output side (class 0x2300)"


# ---- SDO ------------------------------------------------------------------------------------
def test_expedited_write_and_read_and_abort():
    got = texts(lines("601#2B40600006000000", "581#6040600000000000",
                      "601#4041600000000000", "581#4B41600037020000",
                      "601#2F60600008000000", "581#6060600000000000",
                      "601#2300160110004160", "581#8000160122000008",
                      "601#4000200000000000", "581#8000200000000206"))
    assert got == [
        "SDO write node 1: 0x6040:00 Controlword = 0x0006 (shutdown)",
        "SDO write node 1: 0x6040:00 Controlword confirmed",
        "SDO read node 1: 0x6041:00 Statusword",
        "SDO read node 1: 0x6041:00 Statusword = 0x0237 (Operation enabled)",
        "node 1: CiA 402 state Operation enabled",
        "SDO write node 1: 0x6060:00 Modes of operation = 8 (cyclic synchronous position)",
        "SDO write node 1: 0x6060:00 Modes of operation confirmed",
        "SDO write node 1: 0x1600:01 RPDO1 mapping parameter.Mapped object 1 = 0x60410010 "
        "(0x6041:00 Statusword, 16 bits)",
        "SDO abort node 1: 0x1600:01 RPDO1 mapping parameter.Mapped object 1: 0x08000022 data "
        "cannot be transferred or stored to the application because of the present device "
        "state",
        "SDO read node 1: 0x2000:00 Segment table capacity",
        "SDO abort node 1: 0x2000:00 Segment table capacity: 0x06020000 object does not exist "
        "in the object dictionary",
    ]


def test_sdo_fields_for_json():
    evs = list(decode_lines(lines("602#2B17100064000000", "582#6017100000000000",
                                  "602#2300140102030080", "582#8000140130000906")))
    assert evs[0].fields == {"service": "write", "mode": "expedited", "step": "request",
                             "index": 0x1017, "sub": 0, "name": "Producer heartbeat time",
                             "value": 100}
    assert evs[1].fields["step"] == "done" and evs[1].fields["value"] == 100
    assert evs[3].fields == {"service": "abort", "by": "server", "index": 0x1400, "sub": 1,
                             "name": "RPDO1 communication parameter.COB-ID used by RPDO",
                             "abort_code": 0x06090030,
                             "abort_meaning": "invalid value for parameter (download only)"}


def test_segmented_upload_is_reassembled():
    got = texts(lines("601#4008100000000000", "581#4108100013000000",
                      "601#6000000000000000", "581#0068616C2D68696C",
                      "601#7000000000000000", "581#1020736572766F20",
                      "601#6000000000000000", "581#0564726976650000"))
    assert got == [
        "SDO read node 1: 0x1008:00 Manufacturer device name",
        "SDO read node 1: 0x1008:00 Manufacturer device name, segmented, 19 bytes",
        "SDO read node 1: segment request (toggle 0)", "SDO read node 1: segment, 7 bytes",
        "SDO read node 1: segment request (toggle 1)", "SDO read node 1: segment, 7 bytes",
        "SDO read node 1: segment request (toggle 0)",
        "SDO read node 1: 0x1008:00 Manufacturer device name = 'hal-hil servo drive' "
        "(segmented, 19 bytes)",
    ]


def test_segmented_download_is_reassembled():
    got = texts(lines("601#210021000A000000", "581#6000210000000000",
                      "601#0001020304050607", "581#2000000000000000",
                      "601#1908090A00000000", "581#3000000000000000"))
    assert got[0] == "SDO write node 1: 0x2100:00 Location segment table, segmented, 10 bytes"
    assert got[2:4] == ["SDO write node 1: segment, 7 bytes",
                        "SDO write node 1: segment confirmed"]
    assert got[-1] == ("SDO write node 1: 0x2100:00 Location segment table = 10 bytes "
                       "[01 02 03 04 05 06 07 08 09 0A] (segmented)")


BLOCK_DOWNLOAD = ("601#C60021000A000000", "581#A40021007F000000", "601#0101020304050607",
                  "601#8208090A00000000", "581#A2027F0000000000", "601#D14BCD0000000000",
                  "581#A100000000000000")


def test_block_download_with_crc():
    got = texts(lines(*BLOCK_DOWNLOAD))
    assert got == [
        "SDO block write node 1: 0x2100:00 Location segment table, 10 bytes, CRC",
        "SDO block write node 1: 0x2100:00 Location segment table, block size 127, CRC",
        "SDO block write node 1: segment 1", "SDO block write node 1: segment 2, last",
        "SDO block write node 1: 2 segments acknowledged, next block size 127",
        "SDO block write node 1: end, 4 bytes unused in the last segment, CRC 0xCD4B (ok)",
        "SDO block write node 1: 0x2100:00 Location segment table = 10 bytes "
        "[01 02 03 04 05 06 07 08 09 0A] (block, CRC ok)",
    ]


def test_block_download_retransmission_and_crc_mismatch():
    frames = list(BLOCK_DOWNLOAD)
    # segment 2 lost: the server acknowledges 1, the client sends the rest again from seq 1
    frames[4:5] = ["581#A2017F0000000000", "601#8108090A00000000", "581#A2017F0000000000"]
    assert texts(lines(*frames))[-1].endswith("[01 02 03 04 05 06 07 08 09 0A] (block, CRC ok)")
    bad = list(BLOCK_DOWNLOAD)
    bad[5] = "601#D100000000000000"
    got = texts(lines(*bad))
    assert got[-2].endswith("CRC 0x0000 (mismatch)") and got[-1].endswith("(block, CRC mismatch)")


def test_block_upload_with_crc():
    got = texts(lines("601#A40021007F000000", "581#C60021000A000000", "601#A300000000000000",
                      "581#0101020304050607", "581#8208090A00000000", "601#A2027F0000000000",
                      "581#D14BCD0000000000", "601#A100000000000000"))
    assert got == [
        "SDO block read node 1: 0x2100:00 Location segment table, block size 127, CRC",
        "SDO block read node 1: 0x2100:00 Location segment table, 10 bytes, CRC",
        "SDO block read node 1: start", "SDO block read node 1: segment 1",
        "SDO block read node 1: segment 2, last",
        "SDO block read node 1: 2 segments acknowledged, next block size 127",
        "SDO block read node 1: end, 4 bytes unused in the last segment, CRC 0xCD4B (ok)",
        "SDO block read node 1: 0x2100:00 Location segment table = 10 bytes "
        "[01 02 03 04 05 06 07 08 09 0A] (block, CRC ok)",
    ]


# ---- PDO and CiA 402 state --------------------------------------------------------------
REMAP_TPDO1 = ("601#2300180181010080", "581#6000180100000000",
               "601#2F001A0000000000", "581#60001A0000000000",
               "601#23001A0110004160", "581#60001A0100000000",
               "601#23001A0220006C60", "581#60001A0200000000",
               "601#2F001A0002000000", "581#60001A0000000000",
               "601#2300180181010000", "581#6000180100000000")


def test_pdo_decoded_with_eds_default_then_with_mapping_the_log_wrote():
    got = texts(lines("181#3712D204000008", *REMAP_TPDO1, "181#3712E8030000"),
                kinds=("pdo",))
    assert got == [
        "TPDO1 node 1: 0x6041 Statusword = 0x1237 (Operation enabled), 0x6064 Position "
        "actual value = 1234, 0x6061 Modes of operation display = 8 (cyclic synchronous "
        "position)",
        "TPDO1 node 1: 0x6041 Statusword = 0x1237 (Operation enabled), 0x606C Velocity "
        "actual value = 1000",
    ]


def test_aborted_mapping_write_is_not_applied():
    # the node refuses a mapping entry while the PDO is valid: the old mapping stays
    got = texts(lines("601#23001A0220006C60", "581#80001A0222000008", "181#3712D204000008"),
                kinds=("pdo",))
    assert got[0].startswith("TPDO1 node 1: 0x6041 Statusword = 0x1237 (Operation enabled), "
                             "0x6064 Position actual value = 1234")


def test_pdo_fields_and_json_values():
    ev = next(e for e in decode_lines(lines("181#3712D2FFFFFF08")) if e.kind == "pdo")
    assert ev.fields == {"pdo": "TPDO1", "values": {"0x6041:00": 0x1237, "0x6064:00": -46,
                                                    "0x6061:00": 8}}
    assert json.loads(json.dumps(ev.as_dict()))["fields"]["values"]["0x6064:00"] == -46


def test_pdo_length_cob_id_change_boot_up_and_unknown_cob_id():
    got = texts(lines("181#3712", "181#3712D20400000899",
                      "601#2300180102020000", "581#6000180100000000", "202#3712D204000008",
                      "181#3712D204000008", "701#00", "181#3712D204000008"), kinds=("pdo",))
    assert got == [
        "TPDO1 node 1: 2 bytes, the mapping needs 7: 2 bytes [37 12]",
        "TPDO1 node 1: 0x6041 Statusword = 0x1237 (Operation enabled), 0x6064 Position "
        "actual value = 1234, 0x6061 Modes of operation display = 8 (cyclic synchronous "
        "position) (+1 bytes not mapped)",
        # TPDO1 moved to 0x202 (RPDO1 of node 2 by default: node 2 is not known yet)
        "TPDO1 node 1: 0x6041 Statusword = 0x1237 (Operation enabled), 0x6064 Position "
        "actual value = 1234, 0x6061 Modes of operation display = 8 (cyclic synchronous "
        "position)",
        "PDO 0x181 (no node's PDO has this COB-ID): 7 bytes [37 12 D2 04 00 00 08]",
        # boot-up: back to the EDS default COB-ID
        "TPDO1 node 1: 0x6041 Statusword = 0x1237 (Operation enabled), 0x6064 Position "
        "actual value = 1234, 0x6061 Modes of operation display = 8 (cyclic synchronous "
        "position)",
    ]


def test_rpdo_and_disabled_pdo():
    got = texts(lines("201#0F0008", "301#10270000F4FF", "281#A086010064FF"), kinds=("pdo",))
    assert got == [
        "RPDO1 node 1: 0x6040 Controlword = 0x000F (enable operation), 0x6060 Modes of "
        "operation = 8 (cyclic synchronous position)",
        "RPDO2 node 1: 0x607A Target position = 10000, 0x60B2 Torque offset = -12",
        "TPDO2 node 1: 0x606C Velocity actual value = 100000, 0x6077 Torque actual value = "
        "-156 [PDO not valid]",
    ]


def test_cia402_state_changes_from_the_statusword():
    sws = ["0000", "4002", "2102", "3302", "3702", "3712", "3702", "1702", "1F02", "0802",
           "4002"]
    evs = [e for e in decode_lines(lines(*(f"182#{sw}0000000008" for sw in sws)))
           if e.kind == "state"]
    assert [e.text for e in evs] == [
        "node 2: CiA 402 state Not ready to switch on",
        "node 2: CiA 402 Not ready to switch on -> Switch on disabled",
        "node 2: CiA 402 Switch on disabled -> Ready to switch on",
        "node 2: CiA 402 Ready to switch on -> Switched on",
        "node 2: CiA 402 Switched on -> Operation enabled",
        "node 2: CiA 402 Operation enabled -> Quick stop active",
        "node 2: CiA 402 Quick stop active -> Fault reaction active",
        "node 2: CiA 402 Fault reaction active -> Fault",
        "node 2: CiA 402 Fault -> Switch on disabled",
    ]
    assert evs[4].line == 5 and evs[4].fields == {"from": "Switched on",
                                                  "to": "Operation enabled",
                                                  "statusword": 0x0237}


# ---- EDS per node -------------------------------------------------------------------------
def test_eds_per_node_from_rack_and_robot_configs():
    rack = eds_from_rack_config(CONFIGS / "stanford_arm_mixed.yaml")
    assert rack == {1: PROFILE_EDS["full"], 2: PROFILE_EDS["full"], 3: PROFILE_EDS["full"],
                    4: PROFILE_EDS["plain"], 5: PROFILE_EDS["plain"], 6: PROFILE_EDS["plain"]}
    robot = eds_from_robot_config(CONFIGS / "robot_mixed.yaml")
    assert {n: p.name for n, p in robot.items()} == {
        1: "servo_drive.eds", 2: "servo_drive.eds", 3: "servo_drive.eds",
        4: "plain_drive.eds", 5: "plain_drive.eds", 6: "plain_drive.eds"}
    frames = lines("304#E8030000")
    assert texts(frames, eds=rack) == ["RPDO2 node 4: 0x607A Target position = 1000"]
    assert texts(frames) == ["RPDO2 node 4: 4 bytes, the mapping needs 6: 4 bytes "
                             "[E8 03 00 00]"]
    assert texts(lines("604#4000200000000000"), eds=rack) == [
        "SDO read node 4: 0x2000:00 (not in the EDS)"]


def test_profile_eds_table_matches_firmware_model():
    from firmware_model.drive_profile import PROFILES

    assert {name: p.eds.resolve() for name, p in PROFILES.items()} == {
        name: p.resolve() for name, p in PROFILE_EDS.items()}
    assert PROFILE_EDS["full"] == DEFAULT_EDS


def test_eds_options_and_errors(tmp_path: Path):
    assert parse_eds_option("5=vendor.eds") == (5, Path("vendor.eds"))
    assert parse_eds_option("vendor.eds") == (None, Path("vendor.eds"))
    with pytest.raises(EdsError, match="NODE=FILE"):
        parse_eds_option("200=x.eds")
    with pytest.raises(EdsError, match="no such EDS file"):
        Decoder({1: tmp_path / "missing.eds"})
    (tmp_path / "broken.eds").write_text("not an eds\n")
    with pytest.raises(EdsError, match="not a usable EDS"):
        Decoder(default_eds=tmp_path / "broken.eds")
    (tmp_path / "rack.yaml").write_text("joints:\n  - {node_id: 1, profile: turbo}\n")
    with pytest.raises(EdsError, match=r"joints\[0\]\.profile"):
        eds_from_rack_config(tmp_path / "rack.yaml")


# ---- reading lines, the CLI ---------------------------------------------------------------
def test_reader_keeps_line_numbers_and_refuses_what_candump_never_writes():
    got = [(n, type(m).__name__) for n, m in read_log(
        ["(0.1) vcan0 701#00\n", "garbage\n", "\n", "(0.2) vcan0 123#1\n",
         "(0.3) vcan0 123#0102030405060708090A\n", "(0.4) vcan0 123#R\n",
         "(0.5) vcan0 12345678##1010203\n", "(0.6) can0 181#3702 T\n"])]
    assert got == [(1, "Message"), (2, "BadLine"), (4, "BadLine"), (5, "BadLine"),
                   (6, "Message"), (7, "Message"), (8, "Message")]


def test_cli_bad_lines_exit_1_each_reported_rest_decoded(tmp_path: Path, capsys):
    log = tmp_path / "mixed.log"
    log.write_text("(0.001000) vcan0 701#00\nthis is not a frame\n(0.002000) vcan0 080#05\n"
                   "(0.003000) vcan0 7O1#00\n(0.004000) vcan0 000#0101\n")
    assert decode_main([str(log)]) == 1
    out, err = capsys.readouterr()
    assert err.splitlines() == [f"{log}:2: not candump format: this is not a frame",
                                f"{log}:4: not candump format: (0.003000) vcan0 7O1#00"]
    assert out.splitlines() == ["     1 (0.001000) 701  boot-up node 1",
                                "     3 (0.002000) 080  SYNC counter 5",
                                "     5 (0.004000) 000  NMT start: node 1"]


def test_cli_unreadable_log_bad_config_and_bad_eds_exit_2_one_line(tmp_path: Path, capsys):
    for argv in ([str(tmp_path / "missing.log")], [str(tmp_path)],
                 [str(tmp_path / "x.log"), "--config", str(tmp_path / "none.yaml")],
                 [str(tmp_path / "x.log"), "--rack", str(tmp_path / "none.yaml")],
                 [str(tmp_path / "x.log"), "--eds", f"3={tmp_path / 'none.eds'}"]):
        (tmp_path / "x.log").write_text("(0.1) vcan0 080#\n")
        assert decode_main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("hal-hil: "), err
        assert "Traceback" not in err


def test_cli_json_and_filters(tmp_path: Path, capsys):
    log = tmp_path / "f.log"
    log.write_text("".join(lines("000#8100", "701#00", "702#00", "080#", "601#4041600000000000",
                                 "581#4B41600040020000", "182#4002000000000000")))
    assert decode_main([str(log), "--json", "--node", "1", "--kind", "sdo,nmt"]) == 0
    objs = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [(o["line"], o["kind"], o["node"]) for o in objs] == [
        (1, "nmt", 0), (5, "sdo", 1), (6, "sdo", 1)]
    assert objs[2]["fields"]["value"] == 0x0240 and objs[2]["can_id"] == 0x581
    assert decode_main([str(log), "--kind", "state", "--kind", "heartbeat"]) == 0
    assert shown(capsys.readouterr().out) == [
        "boot-up node 1", "boot-up node 2", "node 1: CiA 402 state Switch on disabled",
        "node 2: CiA 402 state Switch on disabled"]
    with pytest.raises(SystemExit) as exc:
        decode_main([str(log), "--kind", "bogus"])
    assert exc.value.code == 2


def test_cli_eds_from_rack_and_default_eds_option(tmp_path: Path, capsys):
    log = tmp_path / "r.log.gz"
    with gzip.open(log, "wt") as f:
        f.writelines(lines("304#E8030000", "303#E8030000"))
    rack = str(CONFIGS / "stanford_arm_mixed.yaml")
    assert decode_main([str(log), "--rack", rack]) == 0
    assert shown(capsys.readouterr().out) == [
        "RPDO2 node 4: 0x607A Target position = 1000",
        "RPDO2 node 3: 4 bytes, the mapping needs 6: 4 bytes [E8 03 00 00]"]
    assert decode_main([str(log), "--eds", str(PROFILE_EDS["plain"]), "--eds",
                        f"4={DEFAULT_EDS}"]) == 0
    assert shown(capsys.readouterr().out) == [
        "RPDO2 node 4: 4 bytes, the mapping needs 6: 4 bytes [E8 03 00 00]",
        "RPDO2 node 3: 0x607A Target position = 1000"]


def test_decode_frames_api():
    msgs = [can.Message(arbitration_id=0x080, data=b"\x09", is_extended_id=False),
            can.Message(arbitration_id=0x703, data=b"\x05", is_extended_id=False)]
    assert [(e.line, e.text) for e in decode_frames(msgs)] == [
        (1, "SYNC counter 9"), (2, "heartbeat node 3: operational")]


# ---- logs of the embedded system ---------------------------------------------------------
@pytest.fixture(scope="module")
def embedded_logs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("decode")
    logs = {"csp": d / "csp.log", "segments": d / "segments.log"}
    with contextlib.redirect_stdout(io.StringIO()):
        assert hal_hil_main(["--candump", str(logs["csp"])]) == 0
        assert hal_hil_main(["run", str(EXAMPLE), "--mode", "segments", "--candump",
                             str(logs["segments"])]) == 0
    return logs


def test_embedded_log_decodes_every_line(embedded_logs, capsys):
    log = embedded_logs["csp"]
    assert decode_main([str(log)]) == 0
    out = capsys.readouterr().out.splitlines()
    n = len(log.read_text().splitlines())
    assert {int(x.split()[0]) for x in out} == set(range(1, n + 1))
    evs = list(decode_file(log))
    assert not [e for e in evs if e.kind in ("bad", "other")]
    assert evs[6].text == "NMT reset node: all nodes"
    assert [e.text for e in evs[7:13]] == [f"boot-up node {i}" for i in range(1, 7)]
    assert not [e for e in evs if "abort" in e.text or "outside a transfer" in e.text]
    for node in range(1, 7):
        states = [e.fields["to"] for e in evs if e.kind == "state" and e.node == node]
        assert states == ["Switch on disabled", "Operation enabled", "Switched on",
                          "Switch on disabled"], node


def test_embedded_log_tpdo1_values_match_the_raw_bytes(embedded_logs):
    raw = {n: line.split()[2] for n, line in
           enumerate(embedded_logs["csp"].read_text().splitlines(), 1)}
    seen = 0
    for e in decode_file(embedded_logs["csp"]):
        if e.kind == "pdo" and e.fields["pdo"] == "TPDO1":
            sw, pos, mode = struct.unpack("<HiB", bytes.fromhex(raw[e.line].split("#")[1]))
            assert e.fields["values"] == {"0x6041:00": sw, "0x6064:00": pos,
                                          "0x6061:00": mode}
            assert re.fullmatch(rf"TPDO1 node {e.node}: 0x6041 Statusword = 0x{sw:04X} \(.+\), "
                                rf"0x6064 Position actual value = {pos}, 0x6061 Modes of "
                                rf"operation display = {mode} \(.+\)", e.text)
            seen += 1
    assert seen > 1000


def test_embedded_segment_log_block_transfers_complete(embedded_logs):
    evs = list(decode_file(embedded_logs["segments"]))
    assert not [e for e in evs if e.kind in ("bad", "other")]
    done = [e for e in evs if e.kind == "sdo" and e.fields.get("mode") == "block"
            and e.fields.get("step") == "done"]
    assert {(e.node, e.fields["index"]) for e in done} == {
        (n, i) for n in range(1, 7) for i in (0x2100, 0x2200)}
    for e in done:
        assert e.text.endswith("(block, CRC ok)"), e.text
        assert len(bytes.fromhex(e.fields["value"])) % (32 if e.fields["index"] == 0x2100
                                                        else 24) == 0
    assert any(e.kind == "pdo" and e.fields["pdo"] == "TPDO3"
               and "0x2310 Joint status = 0x" in e.text for e in evs)
