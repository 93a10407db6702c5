"""Flight-test evaluation: compare a camera track with truth (simulator truth or GPS logs)."""
