"""Components made only to be refused or to read their figures.

A component that is never elaborated, or whose constructor raises and
leaves it half-made, warns (``UnusedElaboratable``) when collected. These
collect it where it was made, silenced, so the warning (an error under
``make test``) does not land on whichever test the collector runs in."""

import contextlib
import gc
import warnings

from amaranth.hdl import UnusedElaboratable


@contextlib.contextmanager
def unbuilt():
    """Silence and collect the components made inside."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnusedElaboratable)
        yield
        gc.collect()
