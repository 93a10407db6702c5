"""Pinhole geometry: pixels <-> rays, subtended angle, range and camera-frame position."""
