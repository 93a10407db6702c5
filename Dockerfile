# Runway Tracker station: `runway-tracker serve` on the built-in simulated camera by default.
#   docker build -t runway-tracker .
#   docker run --rm -p 127.0.0.1:8080:8080 -v rt-recordings:/data runway-tracker
# Inside the container the API binds 0.0.0.0 (its own network namespace); publish the port on
# the host's loopback as above unless the station must be reachable from the network.
FROM python:3.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    RUNWAY_TRACKER_SERVER__HOST=0.0.0.0 \
    RUNWAY_TRACKER_SERVER__PORT=8080 \
    RUNWAY_TRACKER_RECORDER__PATH=/data/station.sqlite

RUN groupadd --gid 10001 station \
    && useradd --create-home --uid 10001 --gid 10001 --shell /usr/sbin/nologin station \
    && mkdir -p /data /app \
    && chown 10001:10001 /data /app

WORKDIR /app
COPY --chown=10001:10001 . /app

USER 10001:10001
# The README's install (Makefile `install`: a venv in .venv, then pip install -e), without the
# [dev] extras, which only the test suite needs.
RUN python -m venv /app/.venv \
    && /app/.venv/bin/pip install --no-cache-dir -e .
ENV PATH=/app/.venv/bin:$PATH

VOLUME ["/data"]
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8080/api/health', timeout=4)"]
CMD ["runway-tracker", "serve"]
