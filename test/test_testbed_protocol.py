"""The testbed wire protocol (docs/testbed-protocol.md): layout, round trips, and that no
corrupt byte sequence ever becomes a message. Pure: no ROS."""

from __future__ import annotations

import math
import random
import struct
from pathlib import Path

import pytest

from crane_sim.testbed_link import (
    LinkCounters,
    Receiver,
    Sender,
    SequenceTracker,
    StreamDecoder,
    decode_datagram,
)
from crane_sim.testbed_protocol import (
    ARM_MAGIC,
    DEVICE_TO_HOST,
    FRAME_SIZE,
    HOST_TO_DEVICE,
    MAX_PAYLOAD,
    REORDER_WINDOW,
    Arm,
    DeviceState,
    Disarm,
    Frame,
    Heartbeat,
    MotorCommand,
    MsgType,
    Status,
    crc16,
    decode_payload,
    encode,
    encode_frame,
)


def crc16_reference(data: bytes) -> int:
    """Bit-by-bit CRC-16/CCITT-FALSE, written from the definition (not the module's)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


STATE = DeviceState(
    time_us=123456789,
    trolley_counts=-60001,
    swing_counts=2607,
    applied_force=-12.5,
    applied_cmd_seq=40000,
    status=int(Status.ARMED | Status.LIMIT_RIGHT),
)

MESSAGES = [
    STATE,
    DeviceState(0, 2**31 - 1, -(2**31), 0.0, 0, 0),
    MotorCommand(3.25),
    MotorCommand(-50.0),
    Arm(),
    Disarm(),
    Heartbeat(0xFFFFFFFF),
]


def frames_for(msgs, first_seq=0) -> list[bytes]:
    s = Sender(first_seq)
    return [s.frame(m)[1] for m in msgs]


# --- layout -------------------------------------------------------------------------------


def test_crc_is_ccitt_false_with_its_published_check_value():
    assert crc16(b"123456789") == 0x29B1
    assert crc16_reference(b"123456789") == 0x29B1
    rng = random.Random(7)
    for n in (0, 1, 5, 29, 64):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert crc16(data) == crc16_reference(data)


def test_state_frame_is_laid_out_byte_by_byte_as_documented():
    frame = encode(STATE, seq=0x1234)
    assert len(frame) == FRAME_SIZE[MsgType.STATE] == 29
    assert frame[0:2] == b"\xa5\x5a"  # sync
    assert frame[2] == 1  # version
    assert frame[3] == 0x01  # type STATE
    assert frame[4:6] == b"\x34\x12"  # seq, little-endian
    assert frame[6] == 20  # payload length
    p = frame[7:27]
    assert p[0:4] == (123456789).to_bytes(4, "little")
    assert p[4:8] == (-60001).to_bytes(4, "little", signed=True)
    assert p[8:12] == (2607).to_bytes(4, "little", signed=True)
    assert p[12:16] == bytes.fromhex("000048c1")  # -12.5 as IEEE-754 binary32, LE
    assert p[16:18] == (40000).to_bytes(2, "little")
    assert p[18:20] == bytes([0b0001_0010, 0])  # ARMED (bit 4) | LIMIT_RIGHT (bit 1)
    assert frame[27:29] == crc16_reference(frame[2:27]).to_bytes(2, "little")


@pytest.mark.parametrize(
    "msg, type_byte, payload",
    [
        (MotorCommand(-12.5), 0x81, bytes.fromhex("000048c1")),
        (Arm(), 0x82, b"AARM"),
        (Disarm(), 0x83, b""),
        (Heartbeat(258), 0x84, bytes([2, 1, 0, 0])),
    ],
)
def test_host_frames_are_laid_out_as_documented(msg, type_byte, payload):
    frame = encode(msg, seq=7)
    assert frame[:7] == b"\xa5\x5a\x01" + bytes([type_byte, 7, 0, len(payload)])
    assert frame[7:-2] == payload
    assert frame[-2:] == crc16_reference(frame[2:-2]).to_bytes(2, "little")
    assert struct.unpack("<I", b"AARM")[0] == ARM_MAGIC


# --- round trips ----------------------------------------------------------------------------


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_every_message_round_trips_over_a_datagram(msg):
    accept = DEVICE_TO_HOST if isinstance(msg, DeviceState) else HOST_TO_DEVICE
    f = decode_datagram(encode(msg, 65535), accept)
    assert f is not None and f.seq == 65535
    decoded, reason = decode_payload(f)
    assert reason == ""
    assert decoded == msg


def test_stream_decoder_finds_every_frame_whatever_the_chunking():
    msgs = [STATE._replace(time_us=k, trolley_counts=k * 1000 - 7) for k in range(200)]
    stream = b"".join(frames_for(msgs))
    rng = random.Random(3)
    for chunking in ("bytewise", "random", "whole"):
        rx = Receiver(DEVICE_TO_HOST, stream=True)
        got = []
        i = 0
        while i < len(stream):
            n = 1 if chunking == "bytewise" else rng.randrange(1, 80)
            n = len(stream) if chunking == "whole" else n
            got += [r.msg for r in rx.feed(stream[i : i + n])]
            i += n
        assert got == msgs, chunking
        assert rx.counters.frames_ok == 200 and rx.counters.rejected == 0


def test_seq_wraps_from_65535_to_0_without_counting_a_drop():
    rx = Receiver(DEVICE_TO_HOST, stream=True)
    got = rx.feed(b"".join(frames_for([STATE] * 5, first_seq=65533)))
    assert [r.seq for r in got] == [65533, 65534, 65535, 0, 1]
    assert rx.counters.dropped == 0


# --- corruption is counted and dropped, never a message ---------------------------------------


def test_every_single_bit_flip_of_a_state_frame_is_rejected_and_the_next_frame_survives():
    before, victim, after = frames_for(
        [STATE._replace(time_us=1), STATE._replace(time_us=2), STATE._replace(time_us=3)]
    )
    for bit in range(8 * len(victim)):
        bad = bytearray(victim)
        bad[bit // 8] ^= 1 << (bit % 8)
        rx = Receiver(DEVICE_TO_HOST, stream=True)
        got = rx.feed(before + bytes(bad) + after)
        assert [r.msg.time_us for r in got] == [1, 3], f"bit {bit}"
        c = rx.counters
        assert c.bad_checksum + c.bad_header + c.garbage_bytes > 0, f"bit {bit} not counted"
        assert c.dropped == 1  # the victim's seq number is missing


def test_every_single_bit_flip_of_a_datagram_is_rejected_and_counted():
    good = encode(STATE, 9)
    for bit in range(8 * len(good)):
        bad = bytearray(good)
        bad[bit // 8] ^= 1 << (bit % 8)
        c = LinkCounters()
        assert decode_datagram(bytes(bad), DEVICE_TO_HOST, c) is None, f"bit {bit}"
        assert c.rejected == 1 and c.frames_ok == 0


def test_corrupted_checksums_are_counted_one_each_on_udp():
    rx = Receiver(DEVICE_TO_HOST, stream=False)
    frames = frames_for([STATE] * 50)
    for i, f in enumerate(frames):
        if i % 5 == 0:
            f = f[:-1] + bytes([f[-1] ^ 0xFF])
        rx.feed(f)
    assert rx.counters.bad_checksum == 10
    assert rx.counters.frames_ok == 40


def test_decoder_resynchronises_after_garbage_and_counts_it():
    rng = random.Random(11)
    good = frames_for([STATE._replace(time_us=k) for k in range(3)])
    junk = bytes(rng.randrange(256) for _ in range(500)).replace(b"\xa5\x5a", b"\x00\x00")
    rx = Receiver(DEVICE_TO_HOST, stream=True)
    got = rx.feed(good[0] + junk + good[1] + b"\xa5" + good[2])
    assert [r.msg.time_us for r in got] == [0, 1, 2]
    assert rx.counters.garbage_bytes == 501


def test_random_noise_never_decodes_into_a_message():
    rng = random.Random(2024)
    noise = bytes(rng.randrange(256) for _ in range(200_000))
    # Salt it with sync patterns so the decoder has to check thousands of false headers.
    noise = noise.replace(b"\x00", b"\xa5\x5a\x01\x01")
    rx = Receiver(DEVICE_TO_HOST, stream=True)
    assert rx.feed(noise) == []
    c = rx.counters
    assert c.frames_ok == 0 and c.bad_checksum + c.bad_header > 500


def test_a_header_claiming_a_huge_payload_does_not_hide_the_next_frame():
    fake = b"\xa5\x5a\x01\x01\x00\x00" + bytes([MAX_PAYLOAD + 1])
    good = encode(STATE, 0)
    rx = Receiver(DEVICE_TO_HOST, stream=True)
    assert [r.msg for r in rx.feed(fake + good)] == [STATE]
    assert rx.counters.bad_header == 1


def test_wrong_version_type_or_length_is_rejected_even_with_a_valid_crc():
    state_payload = encode(STATE, 0)[7:-2]
    cases = {
        "bad_version": bytearray(encode(STATE, 0)),
        "unknown_type": encode_frame(0x7F, 0, state_payload),
        "wrong_direction": encode(MotorCommand(1.0), 0),
        "bad_length": encode_frame(MsgType.STATE, 0, state_payload[:-2]),
        "bad_length_other_version": b"",
    }
    v = cases["bad_version"]
    v[2] = 2
    v[-2:] = crc16(bytes(v[2:-2])).to_bytes(2, "little")
    cases["bad_version"] = bytes(v)
    w = bytearray(encode_frame(MsgType.STATE, 0, state_payload[:-2]))
    w[2] = 2  # another version may lay STATE out differently: only the CRC can judge
    w[-2:] = crc16(bytes(w[2:-2])).to_bytes(2, "little")
    cases["bad_length_other_version"] = bytes(w)
    expect = {
        "bad_version": "bad_version",
        "unknown_type": "unknown_type",
        "wrong_direction": "unknown_type",
        "bad_length": "bad_header",
        "bad_length_other_version": "bad_version",
    }
    for name, data in cases.items():
        for stream in (True, False):
            rx = Receiver(DEVICE_TO_HOST, stream=stream)
            assert rx.feed(bytes(data)) == [], name
            assert getattr(rx.counters, expect[name]) == 1, (name, stream)


def test_state_with_non_finite_force_and_arm_without_magic_are_invalid():
    nan_state = bytearray(encode(STATE, 0))
    nan_state[7 + 12 : 7 + 16] = struct.pack("<f", math.nan)
    nan_state[-2:] = crc16(bytes(nan_state[2:-2])).to_bytes(2, "little")
    rx = Receiver(DEVICE_TO_HOST, stream=False)
    assert rx.feed(bytes(nan_state)) == []
    assert rx.counters.invalid_payload == 1
    bad_arm = encode_frame(MsgType.ARM, 0, struct.pack("<I", ARM_MAGIC ^ 1))
    dev = Receiver(HOST_TO_DEVICE, stream=True)
    assert dev.feed(bad_arm) == []
    assert dev.counters.invalid_payload == 1


def test_non_finite_motor_command_is_delivered_as_sent_for_the_board_to_reject():
    f = decode_datagram(encode(MotorCommand(math.inf), 0), HOST_TO_DEVICE)
    msg, _ = decode_payload(f)
    assert isinstance(msg, MotorCommand) and math.isinf(msg.force)


def test_encode_refuses_values_the_wire_cannot_carry():
    with pytest.raises(ValueError, match="finite"):
        encode(STATE._replace(applied_force=math.nan), 0)
    with pytest.raises(ValueError, match="wire format"):
        encode(STATE._replace(trolley_counts=2**31), 0)
    with pytest.raises(ValueError, match="MAX_PAYLOAD"):
        encode_frame(MsgType.STATE, 0, bytes(MAX_PAYLOAD + 1))


# --- sequence numbers -------------------------------------------------------------------------


def test_sequence_gaps_count_dropped_frames():
    t = SequenceTracker()
    assert all(t.check(s) for s in (65530, 65531, 65535, 3, 1003))
    assert t.counters.dropped == 3 + 3 + 999


def test_late_or_duplicate_frames_are_discarded_never_delivered():
    t = SequenceTracker()
    assert t.check(100) and t.check(101)
    assert not t.check(101)  # duplicate
    assert not t.check(99)  # late
    assert not t.check(101 - REORDER_WINDOW)
    assert t.check(102)
    assert t.counters.out_of_order == 3 and t.counters.dropped == 0


def test_a_sender_restart_is_followed_from_its_second_frame_and_counted():
    t = SequenceTracker()
    assert t.check(5000)
    assert not t.check(0)  # far behind: a rebooted board, or an old datagram replayed
    assert t.check(1)  # continued: the board rebooted
    assert t.check(2)
    assert t.counters.seq_restarts == 1 and t.counters.out_of_order == 1


def test_a_single_replayed_old_frame_never_moves_the_receiver_back():
    # Found by scripts/measure_link_mangling at 2 % mangled: a STATE datagram replayed from
    # more than REORDER_WINDOW frames back was taken as a board restart, the driver's clock
    # mapping and velocity filters restarted, and APD-SMC drove into the end switch.
    t = SequenceTracker()
    for s in range(1000, 1300):
        assert t.check(s)
    assert not t.check(1300 - 150)  # replayed
    assert t.check(1300)
    assert not t.check(1300 - 200) and not t.check(1300 - 100)  # two old ones in a row
    assert t.check(1301)
    assert t.counters.seq_restarts == 0 and t.counters.out_of_order == 3


def test_receiver_delivers_only_in_order_frames_from_a_reordered_datagram_stream():
    frames = frames_for([STATE._replace(time_us=k) for k in range(6)])
    rx = Receiver(DEVICE_TO_HOST, stream=False)
    got = []
    for i in (0, 1, 3, 2, 4, 4, 5):
        got += [r.msg.time_us for r in rx.feed(frames[i])]
    assert got == [0, 1, 3, 4, 5]
    assert rx.counters.out_of_order == 2  # the late 2 and the repeated 4
    assert rx.counters.dropped == 1  # 2 was skipped when 3 arrived


def test_stream_decoder_keeps_a_split_sync_byte():
    good = encode(STATE, 0)
    d = StreamDecoder(DEVICE_TO_HOST)
    assert d.feed(b"\x00\x00" + good[:1]) == []
    assert d.buffered == 1
    assert d.feed(good[1:]) == [Frame(MsgType.STATE, 0, good[7:-2])]


@pytest.mark.parametrize(
    "msg, seq, wire",
    [
        (
            STATE,
            0x1234,
            "a5 5a 01 01 34 12 14 15 cd 5b 07 9f 15 ff ff 2f 0a 00 00"
            " 00 00 48 c1 40 9c 12 00 c2 ff",
        ),
        (MotorCommand(0.0), 0, "a5 5a 01 81 00 00 04 00 00 00 00 05 c0"),
        (Arm(), 1, "a5 5a 01 82 01 00 04 41 41 52 4d 10 73"),
        (Disarm(), 2, "a5 5a 01 83 02 00 00 d9 93"),
    ],
)  # fmt: skip
def test_the_test_vectors_of_the_protocol_document(msg, seq, wire):
    assert encode(msg, seq).hex(" ") == wire
    doc = (Path(__file__).resolve().parents[1] / "docs" / "testbed-protocol.md").read_text()
    assert wire.replace(" ", "") in doc.replace(" ", "").replace("|", "")
