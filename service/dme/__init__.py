"""Paper C: multi-station range positioning with time-misaligned measurements.

Pure modules (no files, sockets or clock: every time is a parameter):
- range_model: eq. (1)-(2), the DME slant range from a round trip with transponder delay.
- geodesy: WGS84 ECEF/ENU/geodetic conversions through pymap3d.
- projection: eqs. (5)-(7), ranges measured at t_i projected to the fix epoch t_j.
- solver: eqs. (8)-(10) iterated weighted least squares, altitude aiding, eq. (11) coasting.
- dop: HDOP/VDOP and relation (12).
- ekf: a recursive estimator taking each range at its own timestamp (beyond the paper).
- fusion: range+bearing fixes from several unsynchronised ground cameras (beyond the paper).
- trajectory, layouts, simulation: the paper's simulation (Table 1, Table 4, Fig. 9).
"""
