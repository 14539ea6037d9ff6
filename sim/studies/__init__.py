"""Studies over many runs: the builds' area, clock and cycles
(:mod:`.builds`), the engines' speed (:mod:`.bench`) and what tiles cost
(:mod:`.tilecost`)."""
