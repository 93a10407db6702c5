"""Guidance: the track expressed in the frames an autopilot and a pilot use, and its encoding.

Pure code only: no sockets, files or clocks (time is always a parameter).
"""
