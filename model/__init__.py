"""The NumPy model of hshade: the RTL's integer arithmetic, block by block."""
