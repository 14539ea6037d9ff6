"""The serial link (hdl/board/link.py): the packet receiver and its ring
together, fed lines built from the reference's ``packet_bytes`` at the
ROM's full rate, the UART's rate and with random gaps, the ring's output
stalled at random; every named fault, each costing only its own packet;
random faults against ``parse_packets``; the ring overflowing; the ring
alone under random writes, commits, rollbacks and stalls; the status
reply's bytes; and the parameter checks. ``HSHADE_VCD=DIR`` writes each
run's waveform."""

import random
import re
from dataclasses import dataclass, field

import pytest
from amaranth.back import verilog
from amaranth.hdl import Const, Elaboratable, Module, Value
from amaranth.lib import wiring

from hshade.formats.board import (BOARD_STATUS_FIELDS, ESCAPE, FLAG, MAX_PACKET_WORDS,
                                  PACKET_CRC, PacketType, packet_bytes, parse_packets)
from hshade.hdl.board.link import (ENTRY_LAYOUT, PacketReceiver, PacketRing, PacketSender)
from board_bench import simulate
from hshade.sim.engines.harness import CosimMismatch, HeldOutput, unpack
from hshade.sim.flow.verilog import lint
from board_bytes import (Expected, drop, entries_of, expect, flip, garbage, insert, items,
                         mark_error, random_packets, raw_packet, special_words)
from unbuilt import unbuilt

COMMANDS, SHOW, STATUS = PacketType.COMMANDS, PacketType.SHOW, PacketType.STATUS

#: Cycles with nothing taken after the line has gone in that end a run.
QUIET_CYCLES = 1000

#: Cycles a run goes on after the last entry expected, to catch surplus.
EXTRA_CYCLES = 40


class LinkTop(Elaboratable):
    """A receiver writing into a ring, as the board wires them."""

    def __init__(self, *, depth=2048, max_words=MAX_PACKET_WORDS):
        self.receiver = PacketReceiver(max_words=max_words)
        self.ring = PacketRing(depth=depth)

    def elaborate(self, platform):
        m = Module()
        m.submodules.receiver, m.submodules.ring = self.receiver, self.ring
        wiring.connect(m, self.receiver.w, self.ring.w)
        m.d.comb += [self.ring.commit.eq(self.receiver.commit),
                     self.ring.rollback.eq(self.receiver.rollback)]
        return m


@dataclass
class LinkRun:
    """What a run of :func:`run_link` saw: :class:`Expected`'s fields, and
    the cycles run."""
    entries: list = field(default_factory=list)
    packets: int = 0
    bad_packets: int = 0
    lost_bytes: int = 0
    status_requests: int = 0
    cycles: int = 0

    def outcome(self):
        return Expected(self.entries, self.packets, self.bad_packets, self.lost_bytes,
                        self.status_requests)


def run_link(line, *, wanted, depth=2048, max_words=MAX_PACKET_WORDS, period=1, gap=0.0,
             stall=0.0, hold=False, seed=0, name="link"):
    """``line`` (items ``(byte, error)``) into a :class:`LinkTop`, a byte
    every ``period`` cycles (each held back with probability ``gap``), the
    ring's output taken with ``stall`` (and, with ``hold``, not at all until
    the line has gone in). Ends ``EXTRA_CYCLES`` after ``wanted`` entries,
    or after ``QUIET_CYCLES`` with nothing taken."""
    top = LinkTop(depth=depth, max_words=max_words)
    rx, ring = top.receiver, top.ring
    run = LinkRun()
    payload = Value.cast(ring.o.payload)

    async def bench(ctx):
        rng = random.Random(seed)
        output = HeldOutput("entry")
        sent, cycle, last, end = 0, 0, 0, None
        while end is None or cycle < end:
            offer = sent < len(line) and cycle % period == 0 and rng.random() >= gap
            ctx.set(rx.i.valid, offer)
            if offer:
                ctx.set(rx.i.payload.data, line[sent][0])
                ctx.set(rx.i.payload.error, line[sent][1])
                sent, last = sent + 1, cycle
            ready = (not hold or sent == len(line)) and rng.random() >= stall
            ctx.set(ring.o.ready, ready)
            valid = ctx.get(ring.o.valid)
            raw = output.take(valid, ctx.get(payload) if valid else None, ready, name, cycle)
            if raw is not None:
                run.entries.append(unpack(ENTRY_LAYOUT, raw))
                last = cycle
            if ctx.get(rx.commit) and ctx.get(rx.rollback):
                raise CosimMismatch(f"{name}: cycle {cycle}: commit and rollback together")
            run.status_requests += ctx.get(rx.status_request)
            await ctx.tick()
            cycle += 1
            if end is None and sent == len(line):
                if len(run.entries) >= wanted:
                    end = cycle + EXTRA_CYCLES
                elif cycle - last > QUIET_CYCLES:
                    end = cycle
        run.packets, run.bad_packets = ctx.get(rx.packets), ctx.get(rx.bad_packets)
        run.lost_bytes, run.cycles = ctx.get(rx.lost_bytes), cycle

    simulate(top, bench, name)
    return run


def check_link(line, want, **kwargs):
    """Run ``line`` and compare with ``want``, naming the first entry that
    differs."""
    run = run_link(line, wanted=len(want.entries), **kwargs)
    have = run.outcome()
    for k, (a, b) in enumerate(zip(want.entries, have.entries)):
        assert a == b, f"entry {k}: want {a}, have {b}"
    assert len(have.entries) == len(want.entries), \
        f"{len(have.entries)} entries out, {len(want.entries)} expected"
    assert have == want
    return run


def line_of(packets):
    """The items of these ``(kind, words)`` packets, one after another."""
    return items(b"".join(packet_bytes(kind, words) for kind, words in packets))


def good_outcome(packets):
    """What the link gives for these packets, all good."""
    out = Expected(packets=len(packets))
    for kind, words in packets:
        out.entries += entries_of(kind, words)
        out.status_requests += kind == STATUS
    return out


# -- good packets ------------------------------------------------------------

@pytest.mark.parametrize("gap,stall,seed", [(0.0, 0.0, 1), (0.0, 0.5, 2), (0.6, 0.3, 3)])
def test_random_packets(gap, stall, seed):
    """Random COMMANDS (of 0 to 255 words, with FLAG and ESCAPE bytes),
    SHOW and STATUS packets at the ROM's full rate (gap 0) and with gaps:
    every entry once, in order, and nothing else."""
    rng = random.Random(seed)
    packets = random_packets(rng, 14)
    # the longest and the empty COMMANDS packet, whatever was drawn
    packets.insert(rng.randrange(len(packets)), (COMMANDS, special_words(rng, MAX_PACKET_WORDS)))
    packets.insert(rng.randrange(len(packets)), (COMMANDS, []))
    line = line_of(packets)
    want = good_outcome(packets)
    assert expect(line) == want
    check_link(line, want, gap=gap, stall=stall, seed=seed, name=f"link_random_{seed}")


def test_uart_rate():
    """A byte every 250 cycles, as the UART brings them."""
    rng = random.Random(4)
    packets = [(COMMANDS, special_words(rng, 3)), (SHOW, []), (STATUS, []), (COMMANDS, []),
               (COMMANDS, special_words(rng, 2))]
    check_link(line_of(packets), good_outcome(packets), period=250, stall=0.3, seed=4,
               name="link_uart")


# -- named faults ------------------------------------------------------------

#: The packet the faults are done to: the bytes at 3 (0x44) and 7 (0x7F)
#: are plain payload bytes; word 3 is stuffed; the CRC's high byte is last.
B_WORDS = [0x11223344, 0x5555557F, 0xA5A5A5A5, 0x7E7D0102, 0x01020304, 0x0A0B0C0D]


def _fault_cases():
    """name -> (line, bad packets, whether B is delivered, max_words): A, B
    faulted, then C, SHOW, STATUS and D, which must all come out."""
    rng = random.Random(11)
    a, c, d = ((COMMANDS, special_words(rng, n)) for n in (5, 8, 3))
    tail = [c, (SHOW, []), (STATUS, []), d]
    b = items(packet_bytes(COMMANDS, B_WORDS))
    assert b[3][0] == 0x44 and b[7][0] == 0x7F and b[-2][0] != ESCAPE

    def around(bad, bad_packets, delivered=False, max_words=MAX_PACKET_WORDS):
        return line_of([a]) + bad + line_of(tail), bad_packets, delivered, max_words
    noise = insert(items(garbage(12, 20)), 5, [(0x55, 1)])
    return {
        "payload_bit": around(flip(b, 3, 0), 1),
        "crc_bit": around(flip(b, len(b) - 1, 3), 1),
        # B ends early (short) and what follows its false flag is a packet
        # of unknown type 0x55: both bad
        "bit_makes_flag": around(flip(b, 7, 0), 2),
        "dropped_byte": around(drop(b, 4), 1),
        # B's bytes follow A's CRC: ignored, as bytes outside a packet
        "dropped_flag": around(drop(b, 0), 0),
        "escape_before_flag": around(b[:10] + items([ESCAPE]), 1),
        "error_byte": around(mark_error(b, 5), 1),
        "double_flag": around(items([FLAG]) + b, 1, delivered=True),
        "garbage_first": (noise + line_of([a]) + b + line_of(tail), 0, True, MAX_PACKET_WORDS),
        # C has 8 words: the longest packet taken is still taken
        "oversize": around(items(packet_bytes(COMMANDS, special_words(rng, 9))), 1,
                           max_words=8),
        "unknown_type": around(items(raw_packet(9, B_WORDS)), 1),
        "status_reply_from_host": around(
            items(packet_bytes(PacketType.STATUS_REPLY, range(len(BOARD_STATUS_FIELDS)))), 1),
        "show_with_words": around(items(packet_bytes(SHOW, [1, 2])), 1),
        "status_with_words": around(items(packet_bytes(STATUS, [3])), 1),
    }, a, tail


@pytest.mark.parametrize("gap", [0.0, 0.7])
@pytest.mark.parametrize("case", list(_fault_cases()[0]))
def test_fault(case, gap):
    """Each fault costs its packet (counted bad, its words dropped) and
    nothing else: A before it and every packet after it come out whole."""
    cases, a, tail = _fault_cases()
    line, bad, delivered, max_words = cases[case]
    want = expect(line, max_words=max_words)
    packets = [a] + ([(COMMANDS, B_WORDS)] if delivered else []) + tail
    intact = good_outcome(packets)
    assert (want.entries, want.packets, want.bad_packets) == \
        (intact.entries, intact.packets, bad), case
    assert want.lost_bytes == int(case in ("error_byte", "garbage_first"))
    check_link(line, want, max_words=max_words, gap=gap, stall=0.3, seed=len(case),
               name=f"link_{case}")


def _random_fault(rng, line):
    """``line`` (one packet's items) with one random fault: a bit flipped,
    a byte dropped, a byte put in, or a framing error (none on the flag,
    none after the last byte, where a reference and a receiver may differ
    on what belongs to the packet)."""
    where = rng.randrange(1, len(line))
    pick = rng.randrange(4)
    if pick == 0:
        return flip(line, where, rng.randrange(8))
    if pick == 1:
        return drop(line, rng.randrange(len(line)))
    if pick == 2:
        return insert(line, where, [(rng.choice((FLAG, ESCAPE, rng.randrange(256))), 0)])
    return mark_error(line, where)


@pytest.mark.parametrize("seed", [21, 22])
def test_random_faults(seed):
    """Random packets, a third with a random fault, against the reference:
    ``parse_packets`` of the faulted line gives the good packets."""
    rng = random.Random(seed)
    line, faults = [], 0
    for kind, words in random_packets(rng, 36, max_total=600):
        packet = items(packet_bytes(kind, words))
        if rng.random() < 1 / 3:
            packet, faults = _random_fault(rng, packet), faults + 1
        line += packet
    want = expect(line)
    assert want.bad_packets >= faults // 2
    check_link(line, want, gap=0.2, stall=0.3, seed=seed, name=f"link_faults_{seed}")


def test_ring_overflow():
    """A 16-entry ring held full: B (10 words after A's 10) and then a SHOW
    do not fit and are dropped, C (6 words) fits exactly, STATUS needs no
    room; after the ring drains, E comes out."""
    rng = random.Random(31)
    a, b, c, e = ((COMMANDS, special_words(rng, n)) for n in (10, 10, 6, 4))
    line = line_of([a, b, c, (SHOW, []), (STATUS, [])])
    want = expect(line, ring_depth=16)
    assert want == Expected(entries_of(*a) + entries_of(*c), packets=3, bad_packets=2,
                            status_requests=1)
    check_link(line, want, depth=16, hold=True, name="link_overflow")
    # a packet longer than the ring is dropped however fast the ring drains
    line = line_of([(COMMANDS, special_words(rng, 17)), e])
    want = Expected(entries_of(*e), packets=1, bad_packets=1)
    check_link(line, want, depth=16, name="link_longer_than_ring")


# -- the ring alone ----------------------------------------------------------

class _RingModel:
    """The entries a ring holds: written but not committed, and committed
    but not yet out."""

    def __init__(self):
        self.pending, self.committed = [], []

    @property
    def held(self):
        return len(self.pending) + len(self.committed)

    def step(self, put, commit, rollback):
        if put is not None:
            self.pending.append(put)
        if rollback:
            self.pending = []
        elif commit:
            self.committed += self.pending
            self.pending = []


def run_ring(*, depth, cycles, write, commit, rollback, stall, seed, name):
    """A :class:`PacketRing` under random writes (probability ``write``),
    commits, rollbacks (both at once sometimes) and output stalls, against
    :class:`_RingModel`, checking ``space`` and ``w.ready`` every cycle;
    then drained. Returns the entries out, the cycles they left and the
    cycles the ring was full."""
    dut = PacketRing(depth=depth)
    payload = Value.cast(dut.o.payload)
    out, out_cycles, full = [], [], []

    async def bench(ctx):
        rng, model, output = random.Random(seed), _RingModel(), HeldOutput("entry")
        count = cycle = 0
        while cycle < cycles or model.committed:
            busy = cycle < cycles
            space, room = ctx.get(dut.space), model.held < depth
            assert space == depth - model.held, f"{name}: cycle {cycle}: space {space}"
            assert ctx.get(dut.w.ready) == room, f"{name}: cycle {cycle}: w.ready"
            entry = {"word": count, "last": rng.randrange(2), "show": rng.randrange(2)}
            valid = busy and rng.random() < write
            put = entry if valid and room else None
            if not room:
                full.append(cycle)
            ctx.set(dut.w.valid, valid)
            ctx.set(dut.w.payload, entry)
            do_commit = (busy and rng.random() < commit) or not busy
            do_rollback = busy and rng.random() < rollback
            ctx.set(dut.commit, do_commit)
            ctx.set(dut.rollback, do_rollback)
            ready = not busy or rng.random() >= stall
            ctx.set(dut.o.ready, ready)
            got = output.take(ctx.get(dut.o.valid), ctx.get(payload), ready, name, cycle)
            if got is not None:
                item = unpack(ENTRY_LAYOUT, got)
                assert model.committed and item == model.committed[0], \
                    f"{name}: cycle {cycle}: {item} out, {model.committed[:1]} expected"
                out.append(model.committed.pop(0))
                out_cycles.append(cycle)
            count += put is not None
            model.step(put, do_commit, do_rollback)
            await ctx.tick()
            cycle += 1
            assert cycle < cycles + 4 * depth, f"{name}: not drained"

    simulate(dut, bench, name)
    return out, out_cycles, full


@pytest.mark.parametrize("depth,write,commit,rollback,stall,seed,fills", [
    (16, 0.7, 0.15, 0.05, 0.5, 1, True),
    (16, 0.5, 0.3, 0.2, 0.6, 2, True),
    (32, 0.3, 0.1, 0.1, 0.1, 3, False),
    (64, 0.9, 0.05, 0.01, 0.0, 4, True),     # filled by uncommitted entries alone
])
def test_ring_random(depth, write, commit, rollback, stall, seed, fills):
    """Only committed entries out, each once and in order; ``space`` and
    ``w.ready`` as the model's every cycle (rollback winning over a commit
    at the same time), full or not."""
    out, _, full = run_ring(depth=depth, cycles=3000, write=write, commit=commit,
                            rollback=rollback, stall=stall, seed=seed, name=f"ring_{seed}")
    words = [e["word"] for e in out]
    assert len(out) > 100 and words == sorted(set(words))
    assert bool(full) == fills


def test_ring_full_rate():
    """Written and committed every cycle, taken every cycle: an entry
    leaves every cycle, two cycles after its commit."""
    out, cycles, _ = run_ring(depth=16, cycles=300, write=1.0, commit=1.0, rollback=0.0,
                           stall=0.0, seed=5, name="ring_rate")
    assert [e["word"] for e in out] == list(range(300))
    assert cycles == list(range(2, 302))


# -- the status reply --------------------------------------------------------

def status_of(words):
    return dict(zip(BOARD_STATUS_FIELDS, words))


def random_status(rng):
    """Status words, a quarter of their bytes FLAG or ESCAPE."""
    return special_words(rng, len(BOARD_STATUS_FIELDS))


def run_sender(script, *, wanted, stall=0.0, seed=0, name="sender"):
    """A :class:`PacketSender` whose ``request`` and ``status``
    ``script(ctx, dut, cycle, got)`` drives each cycle (``request`` is low
    unless it sets it; ``got``: the bytes so far), ``o`` taken with
    ``stall``. Ends ``EXTRA_CYCLES`` after ``wanted`` bytes. Returns the
    bytes and the cycle each was taken."""
    dut = PacketSender()
    got, cycles = bytearray(), []

    async def bench(ctx):
        rng, output = random.Random(seed), HeldOutput("byte")
        cycle, last, end = 0, 0, None
        while end is None or cycle < end:
            ctx.set(dut.request, 0)
            script(ctx, dut, cycle, bytes(got))
            ready = rng.random() >= stall
            ctx.set(dut.o.ready, ready)
            byte = output.take(ctx.get(dut.o.valid), ctx.get(dut.o.payload), ready, name, cycle)
            if byte is not None:
                got.append(byte)
                cycles.append(cycle)
                last = cycle
            await ctx.tick()
            cycle += 1
            if end is None and len(got) >= wanted:
                end = cycle + EXTRA_CYCLES
            assert cycle - last < QUIET_CYCLES, f"{name}: no byte since cycle {last}"

    simulate(dut, bench, name)
    return bytes(got), cycles


def one_request(words, later):
    """A script: ``words`` and a request at cycle 0, ``later`` from cycle 1
    on (the reply is the snapshot's)."""
    def script(ctx, dut, cycle, got):
        ctx.set(dut.status, status_of(words if cycle == 0 else later))
        if cycle == 0:
            ctx.set(dut.request, 1)
    return script


@pytest.mark.parametrize("stall,seed", [(0.0, 1), (0.3, 2), (0.7, 3), (0.3, 4)])
def test_sender_reply(stall, seed):
    """The bytes of one reply are ``packet_bytes(STATUS_REPLY, words)``
    exactly, and ``parse_packets`` reads the words back."""
    rng = random.Random(seed)
    words = random_status(rng)
    want = packet_bytes(PacketType.STATUS_REPLY, words)
    got, _ = run_sender(one_request(words, random_status(rng)), wanted=len(want),
                        stall=stall, seed=seed, name=f"sender_{seed}")
    assert got == want
    assert parse_packets(got) == [(PacketType.STATUS_REPLY, words)]


@pytest.mark.parametrize("position", [0, 1])
def test_sender_stuffs_the_crc(position):
    """Status words whose CRC's low (high) byte is FLAG or ESCAPE: escaped."""
    rng = random.Random(5 + position)
    while True:
        words = random_status(rng)
        body = bytes((PacketType.STATUS_REPLY, len(words))) + b"".join(
            w.to_bytes(4, "little") for w in words)
        if PACKET_CRC.compute(body).to_bytes(2, "little")[position] in (FLAG, ESCAPE):
            break
    want = packet_bytes(PacketType.STATUS_REPLY, words)
    got, _ = run_sender(one_request(words, words), wanted=len(want), stall=0.4, seed=5,
                        name=f"sender_crc_{position}")
    assert got == want


def test_sender_full_rate():
    """While ``o`` takes every byte, a byte leaves every cycle, the first
    the cycle after the request."""
    words = random_status(random.Random(6))
    want = packet_bytes(PacketType.STATUS_REPLY, words)
    got, cycles = run_sender(one_request(words, words), wanted=len(want), name="sender_rate")
    assert got == want and cycles == list(range(1, len(want) + 1))


def test_sender_request_during_reply():
    """Requests during a reply (two, with the status changed) give one more
    reply, right after, of the status at its own start; a change after
    that start is not in it."""
    rng = random.Random(7)
    first, second, third = (random_status(rng) for _ in range(3))
    one = packet_bytes(PacketType.STATUS_REPLY, first)
    want = one + packet_bytes(PacketType.STATUS_REPLY, second)

    def script(ctx, dut, cycle, got):
        status = first if len(got) < 10 else second if len(got) <= len(one) else third
        ctx.set(dut.status, status_of(status))
        if cycle == 0 or (cycle % 7 == 0 and 10 <= len(got) < 20):
            ctx.set(dut.request, 1)
    got, _ = run_sender(script, wanted=len(want), stall=0.3, seed=7, name="sender_again")
    assert got == want
    assert parse_packets(got) == [(PacketType.STATUS_REPLY, first),
                                  (PacketType.STATUS_REPLY, second)]


# -- Verilog and parameters --------------------------------------------------

def _ports(component):
    """A component's port signals: its signature's members less the
    constant ones (an always-ready ``ready``), which Verilog has no port
    for."""
    return [Value.cast(value) for _, _, value in component.signature.flatten(component)
            if not isinstance(value, Const)]


@pytest.mark.parametrize("make", [PacketReceiver, lambda: PacketRing(depth=16), PacketSender],
                         ids=["receiver", "ring", "sender"])
def test_verilog_lint(tmp_path, make):
    """Each block's Verilog is Verilator-lint clean."""
    component = make()
    path = tmp_path / "link.v"
    path.write_text(verilog.convert(component, name="link", ports=_ports(component),
                                    emit_src=False))
    ok, messages = lint(path, top="link")
    assert ok, messages



@pytest.mark.parametrize("make,message", [
    (lambda: PacketRing(depth=24), "depth must be a power of two of at least 16, not 24"),
    (lambda: PacketRing(depth=8), "depth must be a power of two of at least 16, not 8"),
    (lambda: PacketRing(depth=True), "depth must be a power of two of at least 16, not True"),
    (lambda: PacketRing(depth=16.0), "depth must be a power of two of at least 16, not 16.0"),
    (lambda: PacketReceiver(max_words=0), "max_words must be an integer in 1..255, not 0"),
    (lambda: PacketReceiver(max_words=256), "max_words must be an integer in 1..255, not 256"),
    (lambda: PacketReceiver(max_words="8"), "max_words must be an integer in 1..255, not '8'"),
])
def test_parameters_refused(make, message):
    with unbuilt(), pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        make()
