"""Benchmarks of the controller step, its floors, and the peer whole-body controllers."""
