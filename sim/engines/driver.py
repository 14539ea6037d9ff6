"""One cycle loop for every testbench in the Amaranth simulator.

A testbench is a :class:`Source` (items offered on a valid/ready input,
each until it is taken, with optional gaps), its sinks (outputs taken with
stalls, each checked by :class:`~hshade.sim.engines.harness.HeldOutput`
and recorded as it likes), and when to stop. :func:`drive` runs them
cycle by cycle in one order, which every engine's cycle counts depend on:
the guard (hang window, cycle limit, a planned stop), the source's offer,
the idle test, each sink in turn, the watchers, the source's hand-over,
the clock edge, then what follows it. Random draws happen in the order the
parts are called, so a seed stalls the same cycles wherever it is used.
"""


__all__ = ["STOP", "Source", "drive"]

#: Returned by a guard to end the run before the cycle's offer.
STOP = object()


class Source:
    """``items`` offered on ``valid`` (``set_payload(ctx, item)`` puts one
    on the port), each until ``ready`` takes it; ``gap()``, if given, holds
    the offer back on a cycle when it returns True (drawn only while items
    remain)."""

    def __init__(self, valid, ready, set_payload, items, *, gap=None):
        self.valid, self.ready, self.set_payload = valid, ready, set_payload
        self.items, self.gap = items, gap
        self.sent = 0
        self.cycles = []         # the cycle each item was taken

    @property
    def done(self):
        return self.sent == len(self.items)

    def offer(self, ctx):
        offer = not self.done and (self.gap is None or not self.gap())
        ctx.set(self.valid, offer)
        if offer:
            self.set_payload(ctx, self.items[self.sent])
        return offer

    def taken(self, ctx, offer, cycle):
        """Whether the item offered this cycle was taken (then the next one
        is up)."""
        if not (offer and ctx.get(self.ready)):
            return False
        self.cycles.append(cycle)
        self.sent += 1
        return True


async def drive(ctx, source, sinks, *, guard, idle=None, watch=None, after=None):
    """Run ``source`` and ``sinks`` (each with ``take(ctx, cycle)``, true
    when it took an output) until ``guard(cycle, last)`` returns
    :data:`STOP` (it raises for a hang; ``last`` is the last cycle anything
    was taken, -1 before) or ``idle(ctx, offered)`` is true, after the
    offer; ``watch(ctx, cycle)`` looks at the module after the sinks,
    ``after(cycle)`` after each clock edge. Returns the cycles run."""
    cycle, last = 0, -1
    while True:
        if guard(cycle, last) is STOP:
            return cycle
        offer = source.offer(ctx)
        if idle is not None and idle(ctx, offer):
            return cycle
        for sink in sinks:
            if sink.take(ctx, cycle):
                last = cycle
        if watch is not None:
            watch(ctx, cycle)
        if source.taken(ctx, offer, cycle):
            last = cycle
        await ctx.tick()
        cycle += 1
        if after is not None:
            after(cycle)
