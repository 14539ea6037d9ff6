"""The host's side, below the engines: a scene's command streams, whole
and tiled (:mod:`.commands`), payloads to and from bits
(:mod:`.payloads`), the word codec of the AXI4-Stream top
(:mod:`.words`), the C header and docs/axis.md's word map
(:mod:`.header`), and images (:mod:`.images`)."""
