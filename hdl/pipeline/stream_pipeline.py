"""The base of a fully pipelined unit with one stream in and one stream
out, its datapath on a :class:`~.steps.Stage` under the global stall
``advance = ~o.valid | o.ready``."""

from amaranth.hdl import Module, Signal
from amaranth.lib import wiring, stream
from amaranth.lib.wiring import In, Out

from .latency import built_latency
from .steps import Stage
from .streams import can_take


__all__ = ["StreamPipeline"]


class StreamPipeline(wiring.Component):
    """Base of a fully pipelined unit with one stream in and one stream out.

    A subclass passes its payload layouts and implements :meth:`datapath`;
    the output payload is taken at the step of the latest output value,
    which is the unit's :attr:`latency`, and the valid bits follow it.

    Members
    -------
    i : In(stream.Signature(in_layout))
    o : Out(stream.Signature(out_layout))
    """
    def __init__(self, in_layout, out_layout):
        super().__init__({
            "i": In(stream.Signature(in_layout)),
            "o": Out(stream.Signature(out_layout)),
        })

    @property
    def latency(self):
        """Cycles from an accepted input to its output, with no stall: the
        step of the datapath's outputs, from a build on a throw-away module
        (:func:`built_latency`)."""
        return built_latency(self)

    #: Cycles between accepted inputs at full rate.
    initiation_interval = 1

    def datapath(self, stage, payload):
        """Build the datapath from ``payload`` (at step 0); return the
        output payload (a Value, or a dict of field values)."""
        raise NotImplementedError

    def build(self, m, platform):
        """Build the unit into ``m``; return its :class:`Stage`."""
        advance = Signal()
        m.d.comb += advance.eq(can_take(self.o))
        stage = Stage(m, advance, platform=platform)

        payload = stage.mark(self.i.payload, 0)
        valid = stage.mark(self.i.valid, 0)
        result = self.datapath(stage, payload)
        fields = result if isinstance(result, dict) else {None: result}
        fields = stage.outputs(fields)
        for k, v in fields.items():
            m.d.comb += (self.o.payload if k is None else self.o.payload[k]).eq(v)
        declared = type(self).latency
        if not isinstance(declared, property) and declared != stage.latency:
            raise ValueError(f"{type(self).__name__}: latency {declared} declared, "
                             f"{stage.latency} built")
        m.d.comb += [self.o.valid.eq(stage.at(valid, stage.latency, name="valid", control=True)),
                     self.i.ready.eq(advance)]
        return stage

    def elaborate(self, platform):
        m = Module()
        self.build(m, platform)
        return m
