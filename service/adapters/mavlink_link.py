"""The MAVLink link adapter: the only code that opens MAVLink sockets or serial ports.

The pipeline thread calls `Uplink.on_output(guidance, now_s)` once per processed frame. That
one call reads what the vehicle sent, runs the safety gate (service.guidance.gate), sends the
profiles that are due at the configured rate, and sends the station HEARTBEAT at 1 Hz, so a
stalled pipeline also stops its heartbeat. There is no background thread.

Signing (MAVLink 2): every outgoing frame is signed; incoming frames must carry a valid
signature with a fresh timestamp (service.guidance.signing.verify_frame replaces pymavlink's
check, see there why). Only HEARTBEAT and RADIO_STATUS are let through unsigned, and they are
recorded for display only: the vehicle link (and so guidance) depends on signed HEARTBEATs.
The outgoing timestamp follows UTC, is shared by all links, and is persisted (with a lease
ahead of what was used) so that it never goes backwards across restarts.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import re
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np

# pymavlink picks its wire protocol at import time from this variable; the uplink is MAVLink 2.
os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from calibration.station import Station, camera_to_geodetic, runway_to_camera
from service.errors import ConfigError, InputError
from service.guidance import encode, gate
from service.guidance.compute import Guidance, ned_offset_m
from service.guidance.downlink import VehicleState, apply_message
from service.guidance.link_status import LatencyStats, UplinkStatus
from service.guidance.settings import SIGNING_KEY_ENV, MavlinkSettings, parse_signing_key
from service.guidance.signing import (
    TICKS_PER_S,
    SigningRecord,
    parse_stream_name,
    start_timestamp,
    stream_name,
    ticks_from_unix,
    verify_frame,
)

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # imported earlier without MAVLINK20
    mavutil.set_dialect("ardupilotmega")

__all__ = ["Uplink", "UplinkStatus", "load_signing_key"]

log = logging.getLogger(__name__)

UNSIGNED_ALLOWED = frozenset({"HEARTBEAT", "RADIO_STATUS"})
HEARTBEAT_PERIOD_S = 1.0
RATE_WINDOW_S = 5.0
LATENCY_SAMPLES = 2000
MAX_MESSAGES_PER_POLL = 500
# The persisted reservation runs this far ahead of the timestamps in use (> one save interval).
LEASE_MARGIN_S = 5.0
VEHICLE_LOCAL_MAX_AGE_S = 0.5
_SERIAL_RE = re.compile(r"^((?:/dev/|COM)[^:]+)(?::(\d+))?$")


def load_signing_key(settings: MavlinkSettings, env: dict[str, str] | None = None) -> bytes | None:
    """The 32-byte key from settings.signing_key_file, else from RUNWAY_TRACKER_SIGNING_KEY.

    Raises InputError naming the source (never the key) when it is unreadable or malformed.
    """
    environ = os.environ if env is None else env
    if settings.signing_key_file is not None:
        p = settings.signing_key_file
        try:
            text = p.read_text(encoding="ascii")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(
                f"signing key file {p}: cannot read it ({type(exc).__name__})"
            ) from exc
        source = f"file {p}"
    elif environ.get(SIGNING_KEY_ENV):
        text = environ[SIGNING_KEY_ENV]
        source = f"environment variable {SIGNING_KEY_ENV}"
    else:
        return None
    try:
        return parse_signing_key(text, source)
    except ValueError as exc:
        raise InputError(str(exc)) from exc


@dataclass(slots=True)
class _Link:
    url: str
    conn: Any  # pymavlink mavfile


class Uplink:
    """Guidance uplink and telemetry downlink over one or more mavutil links.

    clock: the station clock, same time base as Guidance.t_capture_s (monotonic seconds for
    live cameras); read immediately before each send for the gate's age check.
    wall_clock: UTC Unix seconds (GPS time, signing timestamps, TIMESYNC).
    """

    def __init__(
        self,
        settings: MavlinkSettings,
        station: Station,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
        env: dict[str, str] | None = None,
    ) -> None:
        self._cfg = settings
        self._station = station
        self._clock = clock
        self._wall = wall_clock
        self._key = load_signing_key(settings, env)
        if self._key is None and settings.require_signing:
            raise ConfigError(
                "mavlink: signing is required: set signing_key_file or "
                f"{SIGNING_KEY_ENV} (64 hex characters), or require_signing: false"
            )
        self._gate_cfg = gate.GateConfig(
            max_age_s=settings.max_age_s,
            rearm_holdoff_s=settings.rearm_holdoff_s,
            max_gap_s=settings.max_gap_s,
            require_link=settings.require_vehicle_link,
        )
        period = 1.0 / settings.rate_hz
        self._schedules = {
            p: gate.RateSchedule(period_s=period, tolerance_s=0.25 * period)
            for p in settings.profiles
        }
        self._hb_schedule = gate.RateSchedule(period_s=HEARTBEAT_PERIOD_S, tolerance_s=0.02)
        self._lock = threading.Lock()
        self._links: list[_Link] = []
        self._gate = gate.GateState()
        self._auto_arm = settings.arm_on_valid
        self._verdict = gate.Verdict.NO_GUIDANCE
        self._last_sent_t: dict[str, float] = {}
        self._sent: dict[str, int] = {}
        self._gate_rejected: dict[str, int] = {}
        self._in_ok: dict[str, int] = {}
        self._in_bad: dict[str, int] = {}
        self._send_times: dict[str, deque[float]] = {}
        self._latency_ms: deque[float] = deque(maxlen=LATENCY_SAMPLES)
        self._vehicle = VehicleState()
        self._unsigned_hb_t: float | None = None
        self._link_ok = False
        self._link_losses = 0
        self._timesync_replies = 0
        self._odometry_resets = 0
        self._persist_errors = 0
        self._t0_s: float | None = None
        self._tx_floor = 0
        self._tx_reserved = 0
        self._next_save_s = 0.0
        self._ts_path = settings.timestamp_path() if self._key is not None else None
        self._rx_restored: dict[tuple[int, int, int], int] = {}
        gpip_x_m = station.runway.threshold_crossing_height_m / math.tan(
            math.radians(station.runway.glide_path_deg)
        )
        self._touchdown_lla = camera_to_geodetic(
            station, runway_to_camera(station, np.array([gpip_x_m, 0.0, 0.0]))
        )
        thr = station.runway.threshold
        self._threshold_lla = np.array([thr.lat_deg, thr.lon_deg, thr.height_m])

    # ----------------------------------------------------------------- lifecycle

    def __enter__(self) -> Self:
        try:
            self._start_signing_state()
            for i, url in enumerate(self._cfg.urls):
                self._links.append(_Link(url=url, conn=self._open(url, i)))
        except BaseException:
            self.close()
            raise
        self._t0_s = self._clock()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        try:
            if self._key is not None and self._ts_path is not None and self._tx_reserved:
                # Nothing is signed after this point: the reservation can shrink to what was used.
                used = max(
                    [self._tx_floor, *(int(k.conn.mav.signing.timestamp) for k in self._links)]
                )
                self._save_signing_state(used + 1)
        except OSError as exc:
            self._persist_failed(exc)
        finally:
            for link in self._links:
                with contextlib.suppress(Exception):
                    link.conn.close()
            self._links.clear()

    def _open(self, url: str, index: int) -> Any:
        m = _SERIAL_RE.match(url)
        try:
            if m is not None:
                conn = mavutil.mavlink_connection(
                    m.group(1),
                    baud=int(m.group(2) or 57600),
                    source_system=self._cfg.source_system,
                    source_component=self._cfg.source_component,
                    autoreconnect=True,
                )
            else:
                conn = mavutil.mavlink_connection(
                    url,
                    source_system=self._cfg.source_system,
                    source_component=self._cfg.source_component,
                    autoreconnect=True,
                )
        except Exception as exc:  # pymavlink raises bare OSError/serial errors/ValueError
            raise InputError(f"mavlink link '{url}' cannot be opened: {exc}") from exc
        conn.mav.robust_parsing = True
        if self._key is not None:
            conn.setup_signing(
                self._key,
                sign_outgoing=True,
                allow_unsigned_callback=_allow_unsigned,
                initial_timestamp=self._tx_floor,
                link_id=(self._cfg.signing_link_id + index) % 256,
            )
            signing = conn.mav.signing
            signing.stream_timestamps.update(self._rx_restored)
            conn.mav.check_signature = lambda buf, sysid, compid: verify_frame(
                signing, buf, sysid, compid
            )
        return conn

    # ----------------------------------------------------------------- signing state

    def _start_signing_state(self) -> None:
        if self._key is None:
            return
        record: SigningRecord | None = None
        if self._ts_path is not None and self._ts_path.exists():
            try:
                record = SigningRecord.from_json(self._ts_path.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, ValueError) as exc:
                raise InputError(
                    f"signing timestamp file {self._ts_path}: {exc}; refusing to start with a "
                    "timestamp that might go backwards (fix or remove the file)"
                ) from exc
            for name, ts in record.rx.items():
                stream = parse_stream_name(name)
                if stream is not None:
                    self._rx_restored[stream] = ts
        elif self._ts_path is None:
            log.warning("mavlink: no signing timestamp file; restarts rely on the UTC clock")
        self._tx_floor = start_timestamp(record, self._wall())
        try:
            self._reserve()
        except OSError as exc:
            raise InputError(
                f"signing timestamp file {self._ts_path}: cannot write it ({exc.strerror}); "
                "set mavlink.signing_timestamp_file to a writable path"
            ) from exc

    def _lease_ticks(self) -> int:
        return int((self._cfg.signing_timestamp_save_s + LEASE_MARGIN_S) * TICKS_PER_S)

    def _reserve(self) -> None:
        base = max(self._tx_floor, ticks_from_unix(self._wall()))
        self._save_signing_state(base + self._lease_ticks())
        self._next_save_s = self._clock() + self._cfg.signing_timestamp_save_s

    def _save_signing_state(self, reserved: int) -> None:
        """Persist the reservation (raises OSError; the reservation counts once written)."""
        if self._ts_path is None:
            self._tx_reserved = reserved
            return
        rx: dict[str, int] = {stream_name(k): v for k, v in self._rx_restored.items()}
        for link in self._links:
            for k, v in link.conn.mav.signing.stream_timestamps.items():
                name = stream_name(k)
                rx[name] = max(rx.get(name, 0), int(v))
        _atomic_write(self._ts_path, SigningRecord(tx_reserved=reserved, rx=rx).to_json())
        self._tx_reserved = reserved

    def _prepare_sign(self, conn: Any) -> None:
        """Bring this link's outgoing timestamp up to the shared floor and to UTC."""
        if self._key is None:
            return
        s = conn.mav.signing
        ts = max(int(s.timestamp), self._tx_floor, ticks_from_unix(self._wall()))
        if ts + 16 >= self._tx_reserved:
            self._tx_floor = ts
            try:
                self._reserve()
            except OSError as exc:
                self._persist_failed(exc)
        s.timestamp = ts

    # ----------------------------------------------------------------- control (any thread)

    def arm(self) -> None:
        """Arm the uplink. Guidance flows once the gate's hold-off of good track has passed."""
        with self._lock:
            self._gate = gate.arm(self._gate)
        log.info("mavlink uplink armed")

    def disarm(self) -> None:
        """Disarm; stays disarmed (also with arm_on_valid) until arm() is called."""
        with self._lock:
            self._gate = gate.disarm(self._gate)
            self._auto_arm = False
        log.info("mavlink uplink disarmed")

    # ----------------------------------------------------------------- pipeline thread

    def on_output(self, guidance: Guidance | None, now_s: float) -> None:
        """Once per processed frame: downlink, gate, due uplink messages, heartbeat."""
        self.poll(now_s)
        with self._lock:
            if self._auto_arm and gate.is_good(guidance):
                self._gate = gate.arm(self._gate)
                self._auto_arm = False  # once: an operator's disarm() must stick
            before = self._gate.run_start_s
            self._gate, self._verdict = gate.observe(
                self._gate, self._gate_cfg, guidance, now_s, self._link_ok
            )
            state = self._gate
        if before is None and state.run_start_s is not None:
            # a new healthy run after a loss: the estimate may jump (ODOMETRY reset_counter)
            self._odometry_resets += 1
        if self._hb_schedule.due(now_s):
            self._hb_schedule = self._hb_schedule.advance(now_s)
            self._send_all("HEARTBEAT", [encode.encode_heartbeat(self._system_status())])
        for profile, sched in list(self._schedules.items()):
            if not sched.due(now_s):
                continue
            if self._try_send(profile, guidance, state):
                self._schedules[profile] = sched.advance(now_s)
        if self._key is not None and now_s >= self._next_save_s:
            self._periodic_save()

    def _periodic_save(self) -> None:
        """Extend the persisted reservation (every signing_timestamp_save_s)."""
        try:
            self._tx_floor = max(
                self._tx_floor, *(int(lk.conn.mav.signing.timestamp) for lk in self._links), 0
            )
            self._reserve()
        except OSError as exc:
            self._persist_failed(exc)

    def _persist_failed(self, exc: OSError) -> None:
        """Keep signing (guidance matters more), but say so: after a restart with a clock
        that went backwards, timestamps could then repeat."""
        self._persist_errors += 1
        self._tx_reserved = max(self._tx_reserved, self._tx_floor + self._lease_ticks())
        self._next_save_s = self._clock() + self._cfg.signing_timestamp_save_s
        if self._persist_errors <= 3 or self._persist_errors % 100 == 0:
            log.error(
                "mavlink: cannot persist the signing timestamp to %s (%s), %d failures",
                self._ts_path,
                exc.strerror,
                self._persist_errors,
            )

    def _system_status(self) -> int:
        if not self._gate.armed:
            return int(mavutil.mavlink.MAV_STATE_STANDBY)
        if self._verdict is gate.Verdict.SEND:
            return int(mavutil.mavlink.MAV_STATE_ACTIVE)
        return int(mavutil.mavlink.MAV_STATE_CRITICAL)

    def _try_send(self, profile: str, g: Guidance | None, state: gate.GateState) -> bool:
        t_send = self._clock()
        verdict = gate.check_send(state, self._gate_cfg, g, t_send, self._last_sent_t.get(profile))
        if verdict is not gate.Verdict.SEND or g is None:
            self._gate_rejected[verdict.value] = self._gate_rejected.get(verdict.value, 0) + 1
            return False
        utc_send = self._wall()
        utc_capture = utc_send - (t_send - g.t_capture_s)
        msgs = self._encode(profile, g, utc_capture, utc_send, t_send)
        self._send_all(profile, msgs)
        self._last_sent_t[profile] = g.t_capture_s
        self._latency_ms.append((t_send - g.t_capture_s) * 1000.0)
        return True

    def _encode(
        self, profile: str, g: Guidance, utc_capture: float, utc_send: float, t_send: float
    ) -> list[Any]:
        cfg = self._cfg
        if profile == "gps_input":
            return [encode.encode_gps_input(g, utc_capture, cfg.gps_id)]
        if profile == "global_position_sensor":
            return [
                encode.encode_global_position_sensor(
                    g,
                    utc_capture_s=utc_capture,
                    utc_send_s=utc_send,
                    target_system=cfg.target_system,
                    target_component=cfg.target_component,
                    sensor_id=cfg.sensor_id,
                )
            ]
        here = np.array([g.lat_deg, g.lon_deg, g.alt_ellipsoid_m])
        if profile == "odometry":
            pos_thr_ned = -ned_offset_m(here, self._threshold_lla)
            return [encode.encode_odometry(g, pos_thr_ned, utc_capture, self._odometry_resets)]
        if profile == "landing_target":
            local = self._vehicle.local_ned
            if local is not None and t_send - local.t_s > VEHICLE_LOCAL_MAX_AGE_S:
                local = None
            off = ned_offset_m(here, self._touchdown_lla)
            return [encode.encode_landing_target(g, off, utc_capture, local)]
        if profile == "deviations":
            return list(encode.encode_deviations(g, self._boot_ms(t_send)))
        raise ValueError(f"unknown uplink profile {profile!r}")

    def _boot_ms(self, now_s: float) -> int:
        return max(0, int((now_s - (self._t0_s or now_s)) * 1000.0))

    def _send_all(self, kind: str, msgs: list[Any]) -> None:
        sent_any = False
        for link in self._links:
            for msg in msgs:
                try:
                    self._prepare_sign(link.conn)
                    link.conn.mav.send(msg)
                    sent_any = True
                except OSError as exc:  # a dead serial port or unreachable host: keep going
                    log.warning("mavlink %s: send failed: %s", link.url, exc)
                self._tx_floor = max(self._tx_floor, int(link.conn.mav.signing.timestamp))
        if sent_any:
            self._sent[kind] = self._sent.get(kind, 0) + 1
            times = self._send_times.setdefault(kind, deque())
            now = self._clock()
            times.append(now)
            while times and now - times[0] > RATE_WINDOW_S:
                times.popleft()

    # ----------------------------------------------------------------- downlink

    def poll(self, now_s: float) -> None:
        """Read everything waiting on every link (bounded), then update the link state."""
        for link in self._links:
            if isinstance(link.conn, mavutil.mavudp):
                self._poll_datagrams(link, now_s)
                continue
            for _ in range(MAX_MESSAGES_PER_POLL):
                try:
                    msg = link.conn.recv_msg()
                except Exception as exc:  # pymavlink may raise anything on a torn frame
                    self._reject(f"parse_error:{type(exc).__name__}")
                    continue
                if msg is None:
                    break
                self._handle(link, msg, now_s)
        with self._lock:
            hb = self._vehicle.heartbeat_t_s
            ok = hb is not None and now_s - hb <= self._cfg.link_timeout_s
            if self._link_ok and not ok:
                self._link_losses += 1
                log.warning(
                    "mavlink: vehicle link lost (no signed HEARTBEAT for %.1f s)",
                    self._cfg.link_timeout_s,
                )
            self._link_ok = ok

    def _poll_datagrams(self, link: _Link, now_s: float) -> None:
        """UDP: parse each datagram on its own.

        pymavlink parses UDP as one byte stream, so a torn frame makes it discard bytes of the
        next datagrams (genuine frames included). A MAVLink frame never spans datagrams, so
        whatever is left over at the end of one is dropped before the next is parsed.
        """
        mav = link.conn.mav
        for _ in range(MAX_MESSAGES_PER_POLL):
            try:
                data = link.conn.recv()
            except OSError as exc:
                self._reject(f"socket_error:{type(exc).__name__}")
                return
            if not data:
                return
            _reset_parser(mav)
            try:
                msgs = mav.parse_buffer(bytearray(data)) or []
            except Exception as exc:  # robust parsing should not raise; never die on input
                self._reject(f"parse_error:{type(exc).__name__}")
                continue
            if mav.buf_len() > 0:  # a torn frame at the end of the datagram
                self._reject("incomplete_frame")
            for msg in msgs:
                self._handle(link, msg, now_s)
        _reset_parser(mav)

    def _reject(self, reason: str) -> None:
        self._in_bad[reason] = self._in_bad.get(reason, 0) + 1

    def _handle(self, link: _Link, msg: Any, now_s: float) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self._reject("bad_signature" if "signature" in reason.lower() else "bad_data")
            return
        signed = bool(msg.get_signed())
        if self._key is not None and not signed:
            if mtype not in UNSIGNED_ALLOWED:  # pymavlink should have refused it already
                self._reject("unsigned")
                return
            # Let through by the spec's exception, shown for diagnosis, never used for guidance.
            self._reject("unsigned_display_only")
            if mtype == "HEARTBEAT":
                with self._lock:
                    self._unsigned_hb_t = now_s
            return
        if msg.get_srcSystem() != self._cfg.target_system and self._cfg.target_system != 0:
            self._reject("foreign_system")
            return
        self._in_ok[mtype] = self._in_ok.get(mtype, 0) + 1
        if mtype == "TIMESYNC":
            self._on_timesync(link, msg, now_s)
            return
        vehicle = apply_message(self._vehicle, msg, now_s, self._wall())
        with self._lock:
            self._vehicle = vehicle

    def _on_timesync(self, link: _Link, msg: Any, now_s: float) -> None:
        """Answer a TIMESYNC request (tc1 = 0) with our UTC in ns (PX4 maps time_usec so)."""
        if msg.tc1 != 0:
            return  # a reply to someone's request, not a request to us
        reply = encode.encode_timesync_reply(int(self._wall() * 1e9), int(msg.ts1))
        try:
            self._prepare_sign(link.conn)
            link.conn.mav.send(reply)
            self._timesync_replies += 1
        except OSError as exc:
            log.warning("mavlink %s: TIMESYNC reply failed: %s", link.url, exc)

    # ----------------------------------------------------------------- status (any thread)

    def status(self) -> UplinkStatus:
        now = self._clock()
        with self._lock:
            v = self._vehicle
            hb = v.heartbeat_t_s
            uhb = self._unsigned_hb_t
            rates: dict[str, float] = {}
            # list()/dict() copies are single C calls under the GIL, safe against the
            # pipeline thread appending meanwhile (a Python-level loop over a deque is not).
            for kind, times in list(self._send_times.items()):
                recent = [t for t in list(times) if now - t <= RATE_WINDOW_S]
                if len(recent) >= 2 and recent[-1] > recent[0]:
                    rates[kind] = (len(recent) - 1) / (recent[-1] - recent[0])
            lat = list(self._latency_ms)
            latency = (
                LatencyStats(
                    count=len(lat),
                    p50_ms=float(np.percentile(lat, 50)),
                    p99_ms=float(np.percentile(lat, 99)),
                    max_ms=float(max(lat)),
                )
                if lat
                else LatencyStats()
            )
            return UplinkStatus(
                armed=self._gate.armed,
                sending=self._verdict is gate.Verdict.SEND and self._gate.armed,
                gate_verdict=self._verdict.value,
                # live, so a stalled pipeline cannot leave a stale "link up" behind
                link_ok=self._link_ok and hb is not None and now - hb <= self._cfg.link_timeout_s,
                signing=self._key is not None,
                vehicle_heartbeat_age_s=None if hb is None else now - hb,
                unsigned_heartbeat_age_s=None if uhb is None else now - uhb,
                vehicle_system_status=v.system_status,
                link_losses=self._link_losses,
                sent=dict(self._sent),
                gate_rejected=dict(self._gate_rejected),
                incoming_accepted=dict(self._in_ok),
                incoming_rejected=dict(self._in_bad),
                rates_hz=rates,
                latency=latency,
                vehicle_global_position=v.global_position,
                vehicle_gps=v.gps,
                vehicle_gps2=v.gps2,
                vehicle_attitude=v.attitude,
                vehicle_altitude=v.altitude,
                vehicle_time_offset_s=v.time_offset_s,
                timesync_replies=self._timesync_replies,
                signing_persist_errors=self._persist_errors,
                links=tuple(self._cfg.urls),
            )

    def mark_estimate_reset(self) -> None:
        """Tell ODOMETRY consumers the estimate jumped (e.g. a new track was acquired)."""
        self._odometry_resets += 1


def _reset_parser(mav: Any) -> None:
    """Empty pymavlink's receive buffer (its attributes as of pymavlink 2.4.50)."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavutil.mavlink.HEADER_LEN_V1 + 2


def _allow_unsigned(mav: Any, msg_id: int) -> bool:
    return msg_id in (
        mavutil.mavlink.MAVLINK_MSG_ID_HEARTBEAT,
        mavutil.mavlink.MAVLINK_MSG_ID_RADIO_STATUS,
    )


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
