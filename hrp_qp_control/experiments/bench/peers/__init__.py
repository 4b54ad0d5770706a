"""Peer whole-body controllers (TSID, PlaCo) run in their own venvs on a common scenario."""
