"""The Verilog flow: generating Verilog and linting it (:mod:`.verilog`,
with the waivers of ``lint.vlt``), the units by name (:mod:`.units`),
their pipeline schedules (:mod:`.schedule`), synthesis, placement and
routing (:mod:`.synth`) and the formal proofs (:mod:`.formal`)."""
