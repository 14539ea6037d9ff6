"""The step builder, :class:`Stage`: registers that load on one enable,
each value placed at the step of ``advance`` that holds its item.

Steps
-----
A :class:`Stage` counts *steps* of ``advance``: a pipeline's input is at
step 0, and a register loaded from values of step k holds them at step
k + 1. The builder records the step of each value it makes (a register, a
product, a table read, a delay) and of each value declared to it with
:meth:`Stage.mark` (an input, a register built by hand); an expression is
at the step of the recorded signals it reads. A value it knows nothing of
is *held*: a configuration port that the user holds stable while items are
in flight, a phase bit. A held value has no step and is never delayed.

- ``stage.reg(v)`` is at the step after ``v``'s. An expression that reads
  values of two steps would combine two items, and is refused with the
  signals named;
- ``stage.at(v, k)`` is ``v`` delayed to step k, and ``stage[v]`` is ``v``
  at the step being built. The delay line is built once per value and
  shared by its readers; its form follows :meth:`Stage.delay`'s rule (a
  ring in a memory when long and wide, else registers);
- a datapath's latency is the step of its outputs (:meth:`Stage.outputs`),
  and a unit's public latency is read from a build of its datapath
  (:func:`measure`), not typed in.

Named steps (``with stage.step("normalize"):``) name the registers made in
them and the rows of the schedule (:func:`schedule_of`); a scope (``with
stage.scope("log2", start=x):``) prefixes the names of an embedded datapath
and counts its steps from its input's. For example::

    def twice_plus(stage, x, y):            # x at step 0, y at step 2
        with stage.scope("tp", start=x):
            with stage.step("double"):      # step 1, reads step 0
                d = stage.reg(x << 1, name="d")              # tp_double_d
            with stage.step("add", at=3):   # step 3, reads step 2
                s = stage.reg(stage[d] + y, name="s")        # d: one register
        return s                                             # step 3

Why this form. Amaranth expressions are immutable trees with no public way
to rewrite them, so a read that needs a delay is written out
(``stage[v]``), where the code shows it, rather than found and replaced;
what the builder can see is which signals an expression reads, which is
enough to refuse a misaligned one. A Signal is the one object an
expression is built on that has an identity, so steps are recorded per
Signal (by ``id``, Signals are not hashable). Named steps are context
managers, as ``m.If`` and ``m.Case`` are: a block of code is a step, and
leaving it moves the cursor on. Registers whose place is set by the phase
of a shared resource rather than by a delay (the light unit's two-cycle
multipliers) are declared with :meth:`Stage.share`.
"""

import contextlib
from dataclasses import dataclass

from amaranth.hdl import Cat, Signal, Value
from amaranth.lib import data
from amaranth.lib.memory import Memory

from ..dsp import product_register


__all__ = ["MEMORY_DELAY_MIN", "MEMORY_DELAY_WIDTH", "MEMORY_DELAY_BITS", "Stage"]

#: Data delays of this many steps or more are memories (:meth:`Stage.delay`).
MEMORY_DELAY_MIN = 8
#: ... and at least this many bits wide (a narrower one is a few registers).
MEMORY_DELAY_WIDTH = 8
#: Width of a stage's step counter: delays up to 2^MEMORY_DELAY_BITS steps.
MEMORY_DELAY_BITS = 8


def _signals_read(value):
    """The signals an expression reads. (``_rhs_signals`` is Amaranth's own
    walk of an expression, internal but stable through the 0.5 series the
    project pins; there is no public one.)"""
    return value._rhs_signals()


@dataclass
class _Made:
    """A value the builder placed: its signal, step, the step (block) of
    the code that made it, and what it is (for the schedule)."""
    signal: Signal
    step: int
    block: str
    kind: str


@dataclass
class _DelayLine:
    """The taps of one value's delay: ``{step: value at that step}``."""
    name: str
    made: int
    control: bool
    taps: dict


class Stage:
    """Builds registers that load on one enable, and knows at which step
    each value it made holds its item (see the module's "Steps").

    A register is *data* unless built with ``control=True``: data registers
    do not reset (their value means nothing until the valid bit beside them
    says so), and only the valid bits do, which keeps the reset's fan-out
    small and the simulated model lean. ``tests/test_shader.py::
    test_reset_mid_frame`` fails for a valid bit of the shading module left
    without reset (the walker's ``pix_valid``, for one: three of its four
    cases). A valid bit is an input marked at step 0 and read with
    ``stage.at(valid, k, control=True)``: its chain is built by the reads.

    Parameters
    ----------
    m : Module
    advance : Value
        The pipeline's enable.
    platform : the elaboration's platform; on a
        :class:`~hshade.hdl.dsp.DspTarget`, :meth:`product` is a DSP block.
    """
    def __init__(self, m, advance, *, platform=None):
        self.m = m
        self.advance = advance
        self.platform = platform
        #: The step of the outputs, once :meth:`outputs` has placed them.
        self.latency = None
        self._counter = None
        self._made = {}          # id(signal) -> _Made
        self._lines = {}         # (id(value), control) -> _DelayLine
        self._keep = []          # the values whose ids key _lines, kept alive
        self._held = []          # (block, name) of registers of held values
        self._segments = []      # (name, from step or None, steps, ring) of each delay
        self._steps = []         # (step, block): the named steps, in order
        self._prefix = ()
        self._block = None       # (full name, step) of the open step
        self._now = 0
        self._reach = 0

    # -- where values are -------------------------------------------------

    @property
    def now(self):
        """The step that reads go to: inside step k, k - 1 (the step's
        registers are loaded from it); after it, k."""
        return self._now

    def full_name(self, name):
        """``name`` prefixed with the open scopes and step, as the
        registers made here are named (for signals a helper makes itself)."""
        block = (self._block[0],) if self._block else self._prefix
        return "_".join(block + (name,))

    def _scope_name(self, name):
        return "_".join(self._prefix + (name,))

    def _record(self, sig, step, kind):
        block = self._block[0] if self._block else "_".join(self._prefix)
        self._made[id(sig)] = _Made(sig, step, block, kind)
        if kind not in ("delay", "ring"):     # a delay is made for a reader, who is there
            self._reach = max(self._reach, step)
            if self._block is None:           # outside a step, the steps go on from it
                self._now = max(self._now, step)

    def _steps_read(self, value):
        """``{step: [names]}`` of the recorded signals that ``value`` reads."""
        found = {}
        for sig in _signals_read(Value.cast(value)):
            made = self._made.get(id(sig))
            if made is not None and made.signal is sig:
                found.setdefault(made.step, []).append(sig.name)
        return found

    def step_of(self, value, *, what=None):
        """The step of ``value``, or ``None`` for a held value. An
        expression reading two steps raises ``ValueError``."""
        found = self._steps_read(value)
        if len(found) > 1:
            parts = "; ".join(f"step {s}: {', '.join(sorted(names))}"
                              for s, names in sorted(found.items()))
            raise ValueError(f"{what or 'an expression'} reads values of different steps "
                             f"({parts}); bring them to one step with Stage.at()")
        return next(iter(found), None)

    def mark(self, value, step=None):
        """Record that ``value`` (a Signal, or a View of one) holds its item
        at ``step`` (default :attr:`now`): an input, or a signal driven
        ahead of the values it is made of. Returns ``value``."""
        sig = Value.cast(value)
        if not isinstance(sig, Signal):
            raise TypeError(f"only a Signal or a View of one can be marked, not {value!r}")
        self._record(sig, self._now if step is None else step, "input")
        return value

    def placed(self, *values, name="in"):
        """The inputs of a datapath, placed: a value the builder knows is
        returned as it is; a held one (from a caller that counts its steps
        by hand) as a copy made at :attr:`now`, so that the datapath's own
        delays are built. Returns a tuple."""
        out = []
        for k, value in enumerate(values):
            if self.step_of(value) is None:
                copy = Signal(Value.cast(value).shape(), name=self.full_name(f"{name}{k}"))
                self.m.d.comb += copy.eq(value)
                self._record(copy, self._now, "input")
                value = value.shape()(copy) if isinstance(value, data.View) else copy
            out.append(value)
        return tuple(out)

    def made(self, value, *sources, steps=1, kind="reg"):
        """Record that ``value`` (a Signal or a View of one, built by hand:
        a register loaded under a condition of its own, a DSP block's
        output) holds the item of ``sources`` ``steps`` steps after them,
        checked as :meth:`reg` checks its value. Returns ``value``."""
        sig = Value.cast(value)
        made = self._source_step(Cat(*sources), sig.name, kind)
        if made is not None:
            self._record(sig, made + steps, kind)
        return value

    def share(self, value, step, *, name):
        """The bits of ``value`` taken as a value of ``step``, with no
        register: for a resource that serves the items of two steps on
        alternate cycles (the light unit's two-cycle multipliers), where
        the phase, not a delay, brings the other item's value there."""
        sig = Signal(Value.cast(value).shape(), name=self.full_name(name))
        self.m.d.comb += sig.eq(value)
        self._record(sig, step, "shared")
        return sig

    # -- named steps --------------------------------------------------------

    @contextlib.contextmanager
    def step(self, name, *, at=None):
        """A named step: the code in it reads the values of the step before
        (``stage[v]``) and makes this step's registers, named
        ``{scope}_{name}_{register}``. It is the step after the last one
        made (or ``at``); a helper's step inside it is the one after it."""
        base = self._block[1] if self._block else self._now
        k = base + 1 if at is None else at
        full = self._scope_name(name)
        self._steps.append((k, full))
        saved = self._now, self._block, self._reach
        self._now, self._block, self._reach = k - 1, (full, k), k
        try:
            yield k
        finally:
            reach = self._reach
            self._now, self._block, self._reach = saved
            self._moved_to(reach)

    @contextlib.contextmanager
    def scope(self, name, *, start):
        """An embedded datapath: its names prefixed with ``name``, its
        steps counted from ``start`` (a value: its step, :attr:`now` for a
        held one; or a step number). After it, the steps go on from its
        last. (No default: a datapath beside another starts where its
        input is, not where the other ended.)"""
        first = start
        if not isinstance(first, int):
            first = self.step_of(first, what=f"the start of {name}")
            first = self._now if first is None else first
        saved = self._prefix, self._now, self._block, self._reach
        self._prefix, self._block = self._prefix + (name,), None
        self._now = self._reach = first
        try:
            yield
        finally:
            reach = max(self._reach, self._now)
            self._prefix, self._now, self._block, self._reach = saved
            self._moved_to(reach)

    def _moved_to(self, reach):
        """After a nested step or scope that made values up to ``reach``:
        inside a step, that step reaches there; outside, the cursor moves."""
        self._reach = max(self._reach, reach)
        if self._block is None:
            self._now = max(self._now, reach)

    # -- registers ------------------------------------------------------------

    def _source_step(self, value, name, kind):
        """The step ``value`` is read at for a register ``name``. Inside
        step k that is k - 1, or a later step whose values were all made in
        step k itself (a helper's second register, such as a product's
        after its operands'): an older value was meant to be read through
        :meth:`at`, and a newer one means the step is misplaced."""
        made = self.step_of(value, what=name)
        if made is None or self._block is None or kind == "delay" or made == self._block[1] - 1:
            return made
        block, k = self._block
        if made >= k and all(self._made[id(s)].block == block
                             for s in _signals_read(Value.cast(value)) if id(s) in self._made):
            return made
        raise ValueError(f"{name}: reads a value of step {made} in step {k} ({block}), which "
                         f"reads step {k - 1}: "
                         + ("read it as stage.at(value)" if made < k else
                            "the step comes too early (step(..., at=) or a step before it)"))

    def _register(self, value, name, *, shape=None, control=False, kind="reg"):
        value = Value.cast(value)
        made = self._source_step(value, name, kind)
        sig = Signal(shape if shape is not None else value.shape(), name=name,
                     reset_less=not control)
        with self.m.If(self.advance):
            self.m.d.sync += sig.eq(value)
        if made is not None:
            self._record(Value.cast(sig), made + 1, kind)   # a layout's View: its Signal
        elif kind != "delay":
            self._held.append((self._block[0] if self._block else "", name))
        return sig

    def reg(self, value, *, name, shape=None, control=False):
        """A register loaded with ``value`` when the pipeline advances: a
        value of the step after ``value``'s (a held value's register is
        held too)."""
        return self._register(value, self.full_name(name), shape=shape, control=control)

    def product(self, a, b, *, name):
        """``a * b`` in a register, one step later: in the generic RTL a
        ``*`` and a register; on a :class:`~hshade.hdl.dsp.DspTarget`, where
        the operands fit, a MULT18X18D whose output register is that
        register (see :func:`~hshade.hdl.dsp.product_register`)."""
        return product_register(self, a, b, name=name, platform=self.platform)

    def _is_ring(self, width, cycles, control):
        return not control and cycles >= MEMORY_DELAY_MIN and width >= MEMORY_DELAY_WIDTH

    def delay(self, value, cycles, *, name, control=False):
        """``value`` delayed by ``cycles`` pipeline steps.

        A data delay of :data:`MEMORY_DELAY_MIN` steps or more and
        :data:`MEMORY_DELAY_WIDTH` bits or more is a memory (see
        :meth:`_memory_delay`); a shorter or narrower one, or a control one
        (whose registers reset), is a chain of registers. :meth:`at` builds
        its delays by this rule; this is for a value that the builder does
        not place (a held one, a stage whose steps are counted by hand).
        """
        if cycles == 0:
            return value
        return self._delay(Value.cast(value), cycles, name=self.full_name(name), first=0,
                           control=control)[-1]

    def _delay(self, value, cycles, *, name, first, control):
        """The delay itself, as the list of its outputs from step 1 to
        ``cycles`` (a ring's inner steps are ``None``); its registers are
        named ``{name}_d{n}`` for ``n`` from ``first + 1``."""
        made = self.step_of(value, what=name)
        ring = self._is_ring(len(value), cycles, control)
        self._segments.append((name, made, cycles, ring))
        if ring:
            return [None] * (cycles - 1) + [self._memory_delay(value, cycles, name=name,
                                                               first=first)]
        taps = []
        for i in range(first + 1, first + cycles + 1):
            value = self._register(value, f"{name}_d{i}", control=control, kind="delay")
            taps.append(value)
        return taps

    def _step_counter(self):
        """Counts the stage's steps (modulo 2^MEMORY_DELAY_BITS), for the
        memory delays' rings; built once, on first use. Its value never
        matters, only that every ring's ports move with it, so it does not
        reset."""
        if self._counter is None:
            self._counter = Signal(MEMORY_DELAY_BITS, name="delay_step", reset_less=True)
            with self.m.If(self.advance):
                self.m.d.sync += self._counter.eq(self._counter + 1)
        return self._counter

    def _memory_delay(self, value, cycles, *, name, first=0):
        """``cycles - 1`` steps in a memory, then one register.

        The memory is a ring written at the stage's step counter and read,
        through a synchronous port, ``cycles - 2`` entries behind it: that
        port's register is step ``cycles - 1``. Both ports move on
        ``advance``, so a stall holds the ring and the read data. The last
        register lets the memory sit anywhere on the chip (a block RAM's
        read data is slow) and holds the value beside its consumers. The
        ring asks for a block RAM (``ram_style``), where a long, wide delay
        is a fraction of one block instead of a flip-flop per bit and step
        (the savings, and what LUT RAM cost instead, are in
        docs/arithmetic.md).
        """
        behind = cycles - 2
        depth = 1 << behind.bit_length()        # more entries than `behind`
        if depth > 1 << MEMORY_DELAY_BITS:
            raise ValueError(f"{name}: a delay of {cycles} steps exceeds the step counter's "
                             f"{1 << MEMORY_DELAY_BITS}")
        made = self.step_of(value, what=name)
        mem = Memory(shape=value.shape(), depth=depth, init=[], attrs={"ram_style": "block"})
        self.m.submodules[f"{name}_ring"] = mem
        step = self._step_counter()
        write = mem.write_port()
        read = mem.read_port(domain="sync")
        width = (depth - 1).bit_length()
        self.m.d.comb += [write.addr.eq(step[:width]), write.data.eq(value),
                          write.en.eq(self.advance),
                          read.addr.eq((step - behind)[:width]), read.en.eq(self.advance)]
        if made is not None:
            self._record(read.data, made + cycles - 1, "ring")
        return self._register(read.data, f"{name}_d{first + cycles}", kind="delay")

    def lookup(self, words, width, addr, *, name):
        """A synchronous table read: ``words[addr]``, one step later.

        The read port's enable is ``advance``, so the data holds while the
        pipeline stalls, like every other register of it.
        """
        name = self.full_name(name)
        made = self._source_step(addr, name, "table")
        mem = Memory(shape=width, depth=len(words), init=words)
        self.m.submodules[name] = mem
        port = mem.read_port(domain="sync")
        data = Signal(width, name=name)         # the port's data, named
        self.m.d.comb += [port.addr.eq(addr), port.en.eq(self.advance), data.eq(port.data)]
        if made is not None:
            self._record(data, made + 1, "table")
        return data

    # -- reads at a later step ------------------------------------------------

    def at(self, value, step=None, *, name=None, control=False):
        """``value`` at ``step`` (default :attr:`now`): delayed from the
        step it was made at, by the same delay line for every reader (a
        View stays a View). A held value is returned as it is; reading a
        value before the step it is made at raises ``ValueError``.
        ``control``: a valid bit, whose delay registers reset."""
        made = self.step_of(value, what=name)
        if made is None:
            return value
        target = self._now if step is None else step
        raw = Value.cast(value)
        label = name or getattr(raw, "name", None) or "a value"
        if target < made:
            raise ValueError(f"{label}: read at step {target}, before step {made}, "
                             f"where it is made")
        if target == made:
            return value
        line = self._line(raw, made, name, control)
        out = self._tap(line, target)
        return value.shape()(out) if isinstance(value, data.View) else out

    __getitem__ = at

    def _line(self, raw, made, name, control):
        key = (id(raw), control)
        line = self._lines.get(key)
        if line is None:
            if name is not None:
                base = self._scope_name(name)
            elif isinstance(raw, Signal):
                base = raw.name
            else:
                base = "_".join(sorted(n for ns in self._steps_read(raw).values() for n in ns)[:1]
                                ) + "_x"
            line = self._lines[key] = _DelayLine(base, made, control, {made: raw})
            self._keep.append(raw)
        return line

    def _tap(self, line, target):
        """The line's value at ``target``: a tap already built, or the line
        extended from its last tap (or, for a step inside a ring, from the
        tap before it, by a delay of its own)."""
        if target in line.taps:
            return line.taps[target]
        start = max(s for s in line.taps if s < target)
        taps = self._delay(line.taps[start], target - start, name=line.name,
                           first=start - line.made, control=line.control)
        for step, tap in enumerate(taps, start + 1):
            if tap is not None:
                line.taps.setdefault(step, tap)
        return taps[-1]

    def outputs(self, values, *, step=None):
        """``values`` (a dict) brought to one step, the latest of theirs
        (or ``step``): the datapath's outputs. Records that step as
        :attr:`latency` and returns the dict."""
        steps = [s for s in (self.step_of(v, what=str(k)) for k, v in values.items())
                 if s is not None]
        if step is None:
            step = max(steps, default=0)
        self.latency = step
        return {k: self.at(v, step) for k, v in values.items()}

    # -- the schedule ---------------------------------------------------------

    def schedule(self):
        """What the builder made, by step: ``{"steps", "delays", "held"}``.

        ``steps``: ``[{"step", "name", "values"}]`` in step order, a row
        for each step and the named step whose code made values there
        (registers, products, table reads; a helper's register made a step
        later is in its caller's row). ``delays``: ``[{"value", "from",
        "to", "ring"}]``, each segment of a delay line (``from`` is
        ``None`` for a held value's). ``held``: the registers of held
        values."""
        rows = {}
        for made in self._made.values():
            if made.kind in ("input", "delay", "ring"):
                continue
            label = made.signal.name + {"table": " (table)", "shared": " (shared)"}.get(
                made.kind, "")
            rows.setdefault((made.step, made.block), []).append(label)
        for step, block in self._steps:
            rows.setdefault((step, block), [])
        order = {key: n for n, key in enumerate(dict.fromkeys(self._steps))}
        steps = [{"step": step, "name": block, "values": values}
                 for (step, block), values in sorted(
                     rows.items(), key=lambda kv: (kv[0][0], order.get(kv[0], len(order)),
                                                   kv[0][1]))]
        delays = [{"value": name, "from": made, "to": None if made is None else made + cycles,
                   "ring": ring} for name, made, cycles, ring in self._segments]
        return {"steps": steps, "delays": delays, "held": [n for _, n in self._held]}
