"""Tracking: the filter over camera fixes, track management and integrity."""
