"""An RTSP camera for tests: ffmpeg encodes the clip to RTP, a small RTSP server relays it.

Debian's ffmpeg cannot be an RTSP server itself (its RTSP muxer has no listen mode), so this
plays the server's part: ffmpeg sends RTP (MPEG-4 video) to a local UDP port and writes the
SDP; the server answers OPTIONS / DESCRIBE / SETUP / PLAY / TEARDOWN (RFC 2326) on TCP and
forwards each RTP packet interleaved on the RTSP connection (RTP over TCP, channel 0). UDP
transport is declined with 461, so clients fall back to TCP. `kill()` SIGKILLs ffmpeg and drops
the server with every client connection, like a camera losing power.
"""

from __future__ import annotations

import contextlib
import socket
import subprocess
import threading
import time
from pathlib import Path

from tests.e2e.camera_server import listening
from tests.e2e.station_server import free_port

SESSION_ID = "52415754"


def _free_udp_pair() -> int:
    while True:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            port = int(s.getsockname()[1])
        if port % 2 == 0 and port < 65000:
            return port


class RtspCamera:
    def __init__(self, clip: Path, workdir: Path) -> None:
        self.clip = clip
        self.sdp_path = workdir / "cam.sdp"
        self.port = free_port()
        self.proc: subprocess.Popen[bytes] | None = None
        self._listener: socket.socket | None = None
        self._udp: socket.socket | None = None
        self._clients: list[socket.socket] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    @property
    def url(self) -> str:
        return f"rtsp://127.0.0.1:{self.port}/cam"

    def start(self, timeout_s: float = 10.0) -> float:
        """Start ffmpeg and the server; returns the monotonic time the server listens."""
        self._stop.clear()
        rtp_port = _free_udp_pair()
        self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._udp.bind(("127.0.0.1", rtp_port))
        self._udp.settimeout(0.2)
        self.sdp_path.unlink(missing_ok=True)
        self.proc = subprocess.Popen(
            [
                "ffmpeg",
                "-nostdin",
                "-loglevel",
                "quiet",
                "-re",
                "-stream_loop",
                "-1",
                "-i",
                str(self.clip),
                "-an",
                "-c:v",
                "mpeg4",
                "-g",
                "10",
                "-q:v",
                "5",
                "-f",
                "rtp",
                "-sdp_file",
                str(self.sdp_path),
                f"rtp://127.0.0.1:{rtp_port}",
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        end = time.monotonic() + timeout_s
        while not (self.sdp_path.is_file() and self.sdp_path.stat().st_size > 0):
            if self.proc.poll() is not None or time.monotonic() > end:
                raise RuntimeError("ffmpeg RTP sender did not start")
            time.sleep(0.005)
        sdp = self.sdp_path.read_text()
        lst = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        lst.bind(("127.0.0.1", self.port))
        lst.listen(4)
        lst.settimeout(0.2)
        self._listener = lst
        self._threads = [
            threading.Thread(target=self._accept, args=(lst, sdp), daemon=True),
            threading.Thread(target=self._relay, args=(self._udp,), daemon=True),
        ]
        for t in self._threads:
            t.start()
        while not listening(self.port):
            time.sleep(0.002)
        return time.monotonic()

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self.proc = None
        self._stop.set()
        for t in self._threads:
            t.join(5)
        for s in (self._listener, self._udp):
            if s is not None:
                s.close()
        with self._lock:
            for c in self._clients:
                with contextlib.suppress(OSError):
                    c.shutdown(socket.SHUT_RDWR)
                c.close()
            self._clients.clear()
        self._listener = self._udp = None

    # -- server --------------------------------------------------------------------------
    def _accept(self, lst: socket.socket, sdp: str) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = lst.accept()
            except (TimeoutError, OSError):
                continue
            threading.Thread(target=self._serve, args=(conn, sdp), daemon=True).start()

    def _relay(self, udp: socket.socket) -> None:
        while not self._stop.is_set():
            try:
                pkt = udp.recv(65536)
            except (TimeoutError, OSError):
                continue
            frame = b"$\x00" + len(pkt).to_bytes(2, "big") + pkt
            with self._lock:
                playing = list(self._clients)
            for c in playing:
                try:
                    c.sendall(frame)
                except OSError:
                    with self._lock:
                        if c in self._clients:
                            self._clients.remove(c)

    def _serve(self, conn: socket.socket, sdp: str) -> None:
        conn.settimeout(0.5)
        buf = b""
        while not self._stop.is_set():
            try:
                data = conn.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                break
            buf += data
            while b"\r\n\r\n" in buf:
                head, buf = buf.split(b"\r\n\r\n", 1)
                if not self._answer(conn, head.decode("latin-1"), sdp):
                    return
        with contextlib.suppress(OSError):
            conn.close()

    def _answer(self, conn: socket.socket, request: str, sdp: str) -> bool:
        lines = request.split("\r\n")
        method = lines[0].split(" ")[0]
        headers = {
            k.strip().lower(): v.strip() for k, _, v in (ln.partition(":") for ln in lines[1:])
        }
        cseq = headers.get("cseq", "0")
        extra = ""
        body = ""
        status = "200 OK"
        if method == "OPTIONS":
            extra = "Public: OPTIONS, DESCRIBE, SETUP, PLAY, TEARDOWN\r\n"
        elif method == "DESCRIBE":
            body = sdp.replace("c=IN IP4 127.0.0.1", "c=IN IP4 0.0.0.0")
            if "a=control" not in body:
                body = body.rstrip("\r\n") + "\r\na=control:streamid=0\r\n"
            extra = f"Content-Base: {self.url}/\r\nContent-Type: application/sdp\r\n"
        elif method == "SETUP":
            if "TCP" not in headers.get("transport", "").upper():
                status = "461 Unsupported Transport"
            else:
                extra = (
                    f"Transport: RTP/AVP/TCP;unicast;interleaved=0-1\r\nSession: {SESSION_ID}\r\n"
                )
        elif method == "PLAY":
            extra = f"Session: {SESSION_ID}\r\nRange: npt=0.000-\r\n"
            with self._lock:
                self._clients.append(conn)
        elif method == "TEARDOWN":
            with self._lock:
                if conn in self._clients:
                    self._clients.remove(conn)
        else:
            status = "405 Method Not Allowed"
        reply = f"RTSP/1.0 {status}\r\nCSeq: {cseq}\r\n{extra}"
        if body:
            reply += f"Content-Length: {len(body.encode())}\r\n"
        reply += "\r\n" + body
        try:
            conn.sendall(reply.encode("latin-1"))
        except OSError:
            return False
        return method != "TEARDOWN"
