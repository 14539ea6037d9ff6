"""The Amaranth datapath of hshade, one block per module."""
