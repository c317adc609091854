"""The splatfield codec ``.sfz``: significance pruning, SH reduction, quantisation and entropy coding of a
scene file, with a quality knob and fidelity targets (see docs/COMPRESSION.md and docs/FORMAT-SFZ.md)."""
