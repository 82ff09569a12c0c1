# SIL quadcopter image: simulator, autopilot and the `sil` launcher in one image.
# Build from the repository root (the compose file does this):
#   docker build -f docker/Dockerfile -t sil-quad .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    SIL_JIT_CACHE=/opt/sil-jit \
    NUMBA_CPU_NAME=generic
# The compiled hot path's cache (sil_runtime/jit.py) is filled at build time by `sil warm`,
# for a generic CPU of the architecture, so the image starts fast on any host CPU.

WORKDIR /opt/sil
COPY . /opt/sil

# Install the distribution (console scripts sil, sil-sim, sil-autopilot), then drop root:
# nothing here needs privileges, the processes only open UDP/TCP ports above 1024.
RUN pip install --no-cache-dir . \
 && useradd --create-home --uid 10001 --shell /usr/sbin/nologin sil \
 && mkdir -p /opt/sil-jit && chown sil /opt/sil-jit

USER sil
RUN sil warm

# MAVLink: API link (PX4 SITL 14540), GCS link (14550), truth stream (14560) send to
# these; the autopilot binds 14580/18570 for clients that connect with udpout.
EXPOSE 14580/udp 18570/udp

CMD ["sil", "--help"]
