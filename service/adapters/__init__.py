"""Adapters: the only place that does I/O (camera sources, MAVLink link, recorder)."""
