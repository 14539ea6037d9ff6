"""Pipeline plumbing shared by every datapath block.

The arithmetic units are *global-stall* pipelines: every register of a unit
moves on one enable, ``advance``. A stream-facing unit advances when its last
stage is empty or its output is taken::

    advance = ~o.valid | o.ready        i.ready = advance

so one item enters and one leaves per cycle while the consumer is ready, and
nothing moves (nothing is lost, nothing duplicated, the output payload holds)
while it is not. Datapaths are written as functions of a :class:`Stage`
builder, so a larger unit (the divider, the power unit, the light unit) can
embed a smaller one's datapath under its own ``advance``.

====================  ==========================================================
``steps``             :class:`Stage`, the step builder: registers on one
                      enable, each value placed at its step, delay lines
``latency``           a unit's latency and schedule, read from a build on a
                      throw-away module: :func:`measure`, :func:`schedule_of`,
                      :func:`latency_of`, :func:`built_latency`
``streams``           the stream-facing register stages: :func:`can_take`,
                      payload registers without reset, :func:`layout_leaves`
``invariants``        :class:`CheckInvariants`, the platform that asserts the
                      design's invariants, and :func:`load_ahead`
``stream_pipeline``   :class:`StreamPipeline`, a unit of one stream in and one
                      stream out on a :class:`Stage`
====================  ==========================================================
"""

from .steps import MEMORY_DELAY_MIN, MEMORY_DELAY_WIDTH, MEMORY_DELAY_BITS, Stage
from .latency import measure, latency_of, built_latency, schedule_of
from .streams import can_take, payload_register, layout_leaves, field_registers
from .invariants import CheckInvariants, checks_invariants, load_ahead
from .stream_pipeline import StreamPipeline


__all__ = ["MEMORY_DELAY_MIN", "MEMORY_DELAY_WIDTH", "MEMORY_DELAY_BITS", "Stage",
           "StreamPipeline", "measure", "latency_of", "built_latency", "schedule_of",
           "layout_leaves", "field_registers", "CheckInvariants", "checks_invariants", "load_ahead",
           "payload_register", "can_take"]
