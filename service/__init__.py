"""Runway Tracker: the runway-side station (vision, geometry, tracking, guidance, adapters, api)."""
