"""The bus-load arithmetic against real CAN frames built bit by bit, and the 70 % check."""

import itertools
import random

import pytest

from hw_adapter.canopen.busload import (
    MAX_LOAD,
    BusLoad,
    BusLoadError,
    Traffic,
    bus_load,
    check_bus,
    frame_bits,
    max_rate,
    node_specs,
)
from hw_adapter.canopen.layout import IP_STATUS, ControllerLayout, CycleMode, PdoSpec, node_pdos


def crc15(bits):
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return [(crc >> (14 - i)) & 1 for i in range(15)]


def frame(can_id, data):
    """A classical base-format data frame: (bits subject to stuffing, the fixed tail)."""
    bits = [0]  # SOF
    bits += [(can_id >> (10 - i)) & 1 for i in range(11)]
    bits += [0, 0, 0]  # RTR, IDE, r0
    bits += [(len(data) >> (3 - i)) & 1 for i in range(4)]
    for byte in data:
        bits += [(byte >> (7 - i)) & 1 for i in range(8)]
    bits += crc15(bits)
    tail = [1] + [1, 1] + [1] * 7 + [1] * 3  # CRC delimiter, ACK slot+delimiter, EOF, IFS
    return bits, tail


def stuffed_length(bits):
    out, run, last = 0, 0, None
    for b in bits:
        out += 1
        run = run + 1 if b == last else 1
        last = b
        if run == 5:
            out += 1  # the complement bit, which starts a new run
            last, run = 1 - b, 1
    return out


@pytest.mark.parametrize("n", range(9))
def test_nominal_length_is_a_real_frames(n):
    bits, tail = frame(0x181, bytes(range(n)))
    assert len(bits) + len(tail) == frame_bits(n)


@pytest.mark.parametrize("n", [0, 1, 4, 8])
def test_no_frame_needs_more_stuff_bits_than_the_worst_case(n):
    rng = random.Random(n)
    worst = 0
    payloads = [bytes([v] * n) for v in (0x00, 0xFF, 0x0F, 0xF0, 0x78, 0x87, 0x3C)]
    payloads += [bytes(rng.randrange(256) for _ in range(n)) for _ in range(300)]
    for can_id, data in itertools.product((0x000, 0x080, 0x1FF, 0x7FF, 0x181), payloads):
        bits, tail = frame(can_id, data)
        worst = max(worst, stuffed_length(bits) + len(tail))
    assert worst <= frame_bits(n, worst_case=True)
    assert worst > frame_bits(n)  # some frame needs stuff bits


def test_the_research_figures_at_1_khz():
    # One SYNC, three RPDOs and three TPDOs of 8 bytes per millisecond on 1 Mbit/s:
    # 72 % nominal, 87 % with worst-case stuffing (shared/reviews, section 1.2).
    traffic = (Traffic("SYNC", 0, 1000.0), *(Traffic(f"PDO{i}", 8, 1000.0) for i in range(6)))
    load = BusLoad(1_000_000, traffic)
    assert load.nominal == pytest.approx((47 + 6 * 111) / 1000)
    assert load.worst_case == pytest.approx((55 + 6 * 135) / 1000)
    assert load.nominal == pytest.approx(0.72, abs=0.01)
    assert load.worst_case == pytest.approx(0.87, abs=0.01)


def _robot():
    return [ControllerLayout.two_axis(n) for n in (1, 2, 3)]


def test_three_nodes_at_1_khz_are_refused_with_alternatives_that_fit():
    with pytest.raises(BusLoadError) as info:
        check_bus(_robot(), CycleMode.CSP, 1000.0, 1_000_000, 0.05)
    err = info.value
    assert err.load.worst_case > MAX_LOAD
    assert err.load.nominal == pytest.approx(0.72, abs=0.02)
    text = str(err)
    assert "beyond the 70 %" in text and "rate_hz=" in text and "mode=ip" in text
    assert "one bus per controller" in text
    rate = int(err.alternatives[0].split("rate_hz=")[1].split()[0])
    assert check_bus(_robot(), CycleMode.CSP, rate, 1_000_000, 0.05).worst_case <= MAX_LOAD
    with pytest.raises(BusLoadError):
        check_bus(_robot(), CycleMode.CSP, rate + 2, 1_000_000, 0.05)
    assert check_bus(_robot(), CycleMode.IP, 100.0, 1_000_000, 0.05).worst_case <= MAX_LOAD
    assert check_bus(_robot()[:1], CycleMode.CSP, 1000.0, 1_000_000, 0.05).worst_case <= MAX_LOAD


def test_500_hz_fits():
    load = check_bus(_robot(), CycleMode.CSP, 500.0, 1_000_000, 0.05)
    assert 0.35 < load.nominal < load.worst_case < 0.5


def test_the_load_counts_what_is_mapped():
    specs = node_specs(_robot(), 500.0, False, IP_STATUS)
    with_offsets = node_specs(_robot(), 500.0, True, IP_STATUS)
    plain = bus_load(specs, CycleMode.CSP, 500.0, 1_000_000, 0.05)
    more = bus_load(with_offsets, CycleMode.CSP, 500.0, 1_000_000, 0.05)
    assert more.nominal - plain.nominal == pytest.approx(3 * 500 * 111 / 1e6)
    ip = bus_load(specs, CycleMode.IP, 500.0, 1_000_000, 0.05)
    names = {t.name for t in ip.traffic}
    assert "RPDO4 node 1" in names and "RPDO1 node 1" not in names


def test_max_rate_is_where_the_load_meets_the_limit():
    specs = [
        (
            1,
            (
                PdoSpec(
                    "tx", 1, ((0x6064, 0, 32), (0x6864, 0, 32)), 1, 1.0, 0.0, frozenset(CycleMode)
                ),
            ),
        )
    ]
    top = max_rate(specs, CycleMode.CSP, 1_000_000, 0.05)
    assert bus_load(specs, CycleMode.CSP, top, 1_000_000, 0.05).worst_case == pytest.approx(
        MAX_LOAD
    )


@pytest.mark.parametrize("mode", list(CycleMode))
@pytest.mark.parametrize("slots", [(0,), (0, 1)])
@pytest.mark.parametrize("velocity_offset", [False, True])
def test_every_pdo_fits_a_frame_and_the_force_offsets_go_every_cycle(mode, slots, velocity_offset):
    pdos = [p for p in node_pdos(slots, 500.0, velocity_offset, IP_STATUS, True) if mode in p.modes]
    assert all(p.data_bytes <= 8 for p in pdos)
    numbers = [(p.direction, p.number) for p in pdos]
    assert len(numbers) == len(set(numbers)), "one mapping per PDO in a mode"
    carrying = [p for p in pdos if any(e[0] & ~0x800 == 0x60B2 for e in p.entries)]
    assert len(carrying) == 1
    ff = carrying[0]
    assert ff.direction == "rx" and ff.trans_type == 1 and ff.per_cycle == 1.0
    assert sorted(e[0] for e in ff.entries if e[0] & ~0x800 == 0x60B2) == [
        0x60B2 + s * 0x800 for s in slots
    ]
    assert all(e[2] == 16 for e in ff.entries if e[0] & ~0x800 == 0x60B2)  # INT16
    if mode is CycleMode.CSP and slots == (0,):
        assert ff.number == 1 and ff.entries[0][0] == 0x607A  # beside the target
    elif mode is CycleMode.CSP:
        assert ff.number == 4  # two targets fill RPDO1
    else:
        assert ff.number == 1  # IP: RPDO4 carries the records, sent ahead


def test_the_force_offsets_load_what_their_frames_take():
    # Three two-axis nodes: one more 4-byte frame per node per cycle, in either mode.
    for mode in CycleMode:
        bare = bus_load(node_specs(_robot(), 250.0, False, IP_STATUS), mode, 250.0, 1_000_000, 0.05)
        ff = bus_load(
            node_specs(_robot(), 250.0, False, IP_STATUS, True), mode, 250.0, 1_000_000, 0.05
        )
        assert ff.nominal - bare.nominal == pytest.approx(3 * 250 * frame_bits(4) / 1e6)
        assert ff.worst_case - bare.worst_case == pytest.approx(
            3 * 250 * frame_bits(4, worst_case=True) / 1e6
        )


def test_the_default_configuration_fits_and_ip_at_500_hz_is_refused_naming_the_way_out():
    # The URL's defaults: ip at 250 Hz with the force offsets (42 % worst case).
    load = check_bus(_robot(), CycleMode.IP, 250.0, 1_000_000, 0.05, force_offset=True)
    assert 0.3 < load.worst_case < 0.5
    with pytest.raises(BusLoadError) as info:
        check_bus(_robot(), CycleMode.IP, 500.0, 1_000_000, 0.05, force_offset=True)
    text = str(info.value)
    assert "force_offset_per_n=0" in text and "rate_hz=" in text
