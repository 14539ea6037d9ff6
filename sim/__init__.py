"""Simulation drivers and the ``hshade`` command line."""
