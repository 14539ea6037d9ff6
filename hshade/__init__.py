"""hshade: a generator of synthesizable RTL for a pipelined 3D shading module.

Subpackages:

- :mod:`hshade.formats` -- every number format, unit configuration and table,
  shared by the RTL and the model;
- :mod:`hshade.hdl` -- the Amaranth datapath, one block per module;
- :mod:`hshade.model` -- the NumPy model, the same integer arithmetic, block
  by block;
- :mod:`hshade.sim` -- simulation drivers and the ``hshade`` command line.
"""

__version__ = "0.1.0"
