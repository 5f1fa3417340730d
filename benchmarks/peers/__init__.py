"""Peer-engine drivers (SPlisHSPlasH, ...) for benchmarks."""
