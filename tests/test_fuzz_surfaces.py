"""Fuzzing every input surface but the frames (issue 10, scope 3; the frames are
tests/test_fuzz.py and bench/fuzz_rack.py): SDO client sequences against the drive's SDO
server, segment tables of random bytes, programs of random and mutated text, robot and rack
configs of random YAML, candump logs with random lines. Nothing crashes or hangs, each refusal
names the problem, and a refused input changes no state (asserted: the object store's values
and the drive's tables are compared before and after every refused frame)."""

from __future__ import annotations

import copy
import random
import struct
from pathlib import Path

import canopen
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_model.segments import decode_inertia_table, decode_location_table
from hal_hil.config import ConfigError, load_robot_config
from hal_hil.decode import decode_lines
from hal_hil.embedded import CONFIGS
from hal_hil.language import CompileError, compile_program
from sim_bridge.config import ConfigError as RackConfigError
from sim_bridge.config import load_rack_config
from tests.conftest import NODE_ID, make_rig

SDO_RX, SDO_TX = 0x600 + NODE_ID, 0x580 + NODE_ID
JOINTS = load_robot_config(CONFIGS / "robot.yaml").joints
PROGRAMS = sorted((CONFIGS / "programs").glob("*.al"))
FUZZ = settings(max_examples=120, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


# ---- the SDO server: client sequences -------------------------------------------------------

OBJECTS = [(0x1000, 0), (0x1006, 0), (0x1017, 0), (0x1016, 1), (0x1400, 1), (0x1600, 0),
           (0x1600, 1), (0x1800, 2), (0x6040, 0), (0x6060, 0), (0x607A, 0), (0x6081, 0),
           (0x605A, 0), (0x6065, 0), (0x2100, 0), (0x2200, 0), (0x2300, 0), (0x1003, 0),
           (0x1010, 1), (0x1018, 1), (0x7777, 0)]


def _initiate(draw) -> bytes:
    index, sub = draw(st.sampled_from(OBJECTS))
    kind = draw(st.sampled_from(["expedited", "segmented", "upload", "block", "block_up",
                                 "raw"]))
    value = draw(st.binary(min_size=4, max_size=4))
    if kind == "expedited":
        n = draw(st.integers(0, 3))
        return struct.pack("<BHB", 0x23 | n << 2, index, sub) + value
    if kind == "segmented":
        return struct.pack("<BHBI", 0x21, index, sub, draw(st.integers(0, 300)))
    if kind == "upload":
        return struct.pack("<BHB", 0x40, index, sub) + b"\0" * 4
    if kind == "block":
        return struct.pack("<BHBI", 0xC6, index, sub, draw(st.integers(0, 300)))
    if kind == "block_up":
        return struct.pack("<BHBBBxx", 0xA4, index, sub, draw(st.integers(0, 127)),
                           draw(st.integers(0, 255)))
    return draw(st.binary(min_size=8, max_size=8))


@st.composite
def sdo_frame(draw) -> bytes:
    what = draw(st.sampled_from(["initiate", "segment", "block_segment", "abort", "end",
                                 "short"]))
    if what == "initiate":
        return _initiate(draw)
    if what == "segment":  # download segment, either toggle, maybe last; or an upload request
        return bytes([draw(st.sampled_from([0x00, 0x10, 0x01, 0x11, 0x0D, 0x60, 0x70]))]) + \
            draw(st.binary(min_size=7, max_size=7))
    if what == "block_segment":
        return bytes([draw(st.integers(1, 127)) | draw(st.sampled_from([0, 0x80]))]) + \
            draw(st.binary(min_size=7, max_size=7))
    if what == "abort":
        return bytes([0x80]) + draw(st.binary(min_size=7, max_size=7))
    if what == "end":  # block download end, block upload ack/end
        return bytes([draw(st.sampled_from([0xC1, 0xC5, 0xCD, 0xA2, 0xA1, 0xA3]))]) + \
            draw(st.binary(min_size=7, max_size=7))
    return draw(st.binary(max_size=7))  # a frame too short for any SDO


def snapshot(rig) -> tuple:
    d = rig.drive
    return (copy.deepcopy(rig.node.store.data_store), d.segments.location_table,
            d.segments.inertia_table,
            d.sm.state, rig.node.nmt.state)


def _refused(answer: list[bytes]) -> bool:
    return not answer or answer[-1][0] == 0x80


@FUZZ
@given(frames=st.lists(sdo_frame(), min_size=1, max_size=25),
       interleave=st.booleans())
def test_sdo_client_sequences_never_break_the_server_and_refusals_change_nothing(
        frames, interleave):
    rig = make_rig()
    for i, data in enumerate(frames):
        if interleave and i % 3 == 2:  # a second client's upload in the middle of a transfer
            data = bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0])
        before = snapshot(rig)
        k = len(rig.link.frames)
        rig.link.deliver(SDO_RX, data)
        answer = [d for _, c, d in rig.link.frames[k:] if c == SDO_TX]
        assert len(answer) <= 1 or all(len(a) == 8 for a in answer)
        if _refused(answer) and not _completes_download(data):
            assert snapshot(rig) == before, (data.hex(), [a.hex() for a in answer])
    # and a master can still talk to it: after an abort, an upload of 0x1000 is answered
    rig.link.deliver(SDO_RX, bytes([0x80, 0, 0, 0, 0, 0, 0x04, 0x05]))
    k = len(rig.link.frames)
    rig.link.deliver(SDO_RX, bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0]))
    answer = [d for _, c, d in rig.link.frames[k:] if c == SDO_TX]
    assert answer and answer[0][:4] == bytes([0x43, 0x00, 0x10, 0x00]), answer


def _completes_download(data: bytes) -> bool:
    """Frames after which a download can have been applied with no answer of its own: none in
    CiA 301 (every completed download is confirmed); kept as the one place to say so."""
    return False


@FUZZ
@given(table=st.binary(max_size=400), index=st.sampled_from([0x2100, 0x2200]))
def test_segment_tables_of_random_bytes_are_refused_and_keep_the_old_table(table, index):
    rig = make_rig()
    before = snapshot(rig)
    try:
        rig.master.sdo.download(index, 0, table)
    except canopen.SdoAbortedError as exc:
        assert exc.code in (0x06090030, 0x06070010, 0x06070012, 0x06070013, 0x08000020,
                            0x08000022, 0x06090031, 0x06090032, 0x06090036), hex(exc.code)
        assert snapshot(rig) == before
    else:  # accepted: it was a well-formed table after all, and that is what is stored
        decode, name = (decode_location_table, "location_table") if index == 0x2100 else \
            (decode_inertia_table, "inertia_table")
        assert getattr(rig.drive.segments, name) == decode(table, rig.node.store.value(0x2000))


# ---- programs ------------------------------------------------------------------------------------

_WORDS = """MOVE TO VIA WITH DURATION = ( ) , ; deg rad mm s 0.5 1 - j1_waist j3_boom ARM ON DO
STOP BEGIN END COBEGIN COEND IF THEN ELSE PRINT " x SCALAR EVENT SIGNAL WAIT PAUSE * / + < > ==
-- WHERE MONITOR ENABLE DISABLE THETA TORQUE deg/s"""
TOKENS = (*_WORDS.split(), "\n")
PROGRAM_TEXT = st.lists(st.sampled_from(TOKENS) | st.text(max_size=3), max_size=60).map(
    " ".join)


def _compiles_or_names_a_place(text: str) -> None:
    try:
        compile_program(text, "t.al", JOINTS)
    except CompileError as exc:
        assert str(exc).startswith("t.al:") and "\n" not in str(exc), str(exc)
        assert exc.line >= 0 and exc.column >= 0


@FUZZ
@given(text=PROGRAM_TEXT)
def test_programs_of_random_text_give_a_program_error_or_compile(text):
    _compiles_or_names_a_place(text)


@FUZZ
@given(program=st.sampled_from(PROGRAMS), seed=st.integers(0, 2**32 - 1),
       edits=st.integers(1, 6))
def test_mutated_example_programs_give_a_program_error_or_compile(program, seed, edits):
    text = list(program.read_text())
    rng = random.Random(seed)
    for _ in range(edits):
        i = rng.randrange(len(text))
        op = rng.choice(("delete", "insert", "replace", "duplicate"))
        c = rng.choice([*list(';(),="-*/ 0.5x\nDO END BEGIN'), chr(rng.randrange(1, 768))])
        if op == "delete":
            del text[i]
        elif op == "insert":
            text.insert(i, c)
        elif op == "replace":
            text[i] = c
        else:
            j = rng.randrange(i, min(len(text), i + 40))
            text[i:i] = text[i:j]
    _compiles_or_names_a_place("".join(text))


# ---- configs -------------------------------------------------------------------------------------

YAML_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True)
    | st.text(max_size=12),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids,
                                                            max_size=4),
    max_leaves=12)


def _mutated(doc: object, rng: random.Random, value: object) -> object:
    """``doc`` with one random node (a mapping value or list item) replaced by ``value``."""
    doc = copy.deepcopy(doc)
    nodes: list[tuple[object, object]] = []

    def walk(x: object) -> None:
        if isinstance(x, dict):
            for k, v in x.items():
                nodes.append((x, k))
                walk(v)
        elif isinstance(x, list):
            for i, v in enumerate(x):
                nodes.append((x, i))
                walk(v)

    walk(doc)
    parent, key = rng.choice(nodes)
    parent[key] = value  # type: ignore[index]
    return doc


def _config_case(tmp_path: Path, name: str, doc: object) -> Path:
    for f in ("servo_drive.eds", "plain_drive.eds", "stanford_arm.xml"):
        (tmp_path / f).write_text((CONFIGS / f).read_text())
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc) if not isinstance(doc, str) else doc)
    return p


@FUZZ
@given(value=YAML_VALUES, seed=st.integers(0, 2**32 - 1), whole=st.booleans(),
       which=st.sampled_from(["robot", "rack"]))
def test_configs_of_random_yaml_are_refused_naming_the_key(tmp_path_factory, value, seed,
                                                           whole, which):
    tmp = tmp_path_factory.mktemp("cfg")
    src = CONFIGS / ("robot.yaml" if which == "robot" else "stanford_arm.yaml")
    doc = value if whole else _mutated(yaml.safe_load(src.read_text()), random.Random(seed),
                                       value)
    p = _config_case(tmp, src.name, doc)
    load, error = (load_robot_config, ConfigError) if which == "robot" else \
        (load_rack_config, RackConfigError)
    try:
        load(p)
    except error as exc:
        assert str(exc).startswith(f"{p}: ") and exc.key and exc.reason, str(exc)


# ---- candump logs --------------------------------------------------------------------------------

GOOD_LINE = "(0000000001.000000) arm 181#3712000000000000"


def test_an_11_bit_identifier_above_7ff_is_a_bad_line():
    """Found by the fuzz below: python-can's reader takes ``800#`` as a standard frame."""
    (event,) = decode_lines(["(0000000001.000000) arm 800#00\n"])
    assert event.kind == "bad" and event.line == 1


@FUZZ
@given(lines=st.lists(st.one_of(st.just(GOOD_LINE), st.text(max_size=60),
                                st.from_regex(r"\([0-9.]{1,20}\) [a-z0-9]{1,5} [0-9A-F#R.]{0,24}",
                                              fullmatch=True)), max_size=30))
def test_candump_logs_with_random_lines_decode_or_name_the_bad_line(lines):
    events = list(decode_lines(line + "\n" for line in lines))
    good = sum(1 for x in lines if x == GOOD_LINE)
    assert sum(1 for e in events if e.kind != "bad" and e.line is not None) >= good
    for e in events:
        if e.kind == "bad":
            assert 1 <= e.line <= len(lines) and e.text.startswith("not candump format")


@pytest.mark.parametrize("seed", range(3))
def test_an_sdo_server_fuzzed_by_hand_seeds_answers_every_request(seed):
    """Every initiate request is answered (CiA 301): a response or an abort, never silence."""
    rng = random.Random(seed)
    rig = make_rig()
    for _ in range(300):
        index, sub = rng.choice(OBJECTS)
        cmd = rng.choice((0x40, 0x23, 0x2B, 0x2F, 0x21, 0xC6, 0xA4))
        data = struct.pack("<BHB", cmd, index, sub) + bytes(rng.randrange(256) for _ in range(4))
        rig.link.deliver(SDO_RX, bytes([0x80, 0, 0, 0, 0, 0, 0x04, 0x05]))  # end anything open
        k = len(rig.link.frames)
        rig.link.deliver(SDO_RX, data)
        assert [d for _, c, d in rig.link.frames[k:] if c == SDO_TX], data.hex()
