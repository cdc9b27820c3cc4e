# HIPSTRESS web application: docker build -t hipstress . && docker run -p 8000:8000 -e HIPSTRESS_SECRET_KEY=... -v hipstress-var:/srv/hipstress/var hipstress
# (podman: podman build --format docker, so that the HEALTHCHECK below is kept; the OCI
# image format has no health check.)

# Stage 1: the wheel (templates, static files, docs and the OrthoLoad data are package
# data, so the image needs no source tree).
FROM python:3.11-slim-bookworm AS wheel
WORKDIR /src
COPY pyproject.toml setup.py MANIFEST.in README.md alembic.ini ./
COPY hipmodel ./hipmodel
COPY app ./app
COPY templates ./templates
COPY static ./static
COPY docs ./docs
RUN pip wheel --no-cache-dir --no-deps -w /wheels .

FROM python:3.11-slim-bookworm

# WeasyPrint's system libraries (Pango, HarfBuzz) and fonts for the PDF reports: DejaVu,
# Noto for the other scripts and Noto CJK for Chinese, Japanese and Korean patient names.
# The system font cache is built here, so no start has to build one.
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        libpango-1.0-0 libpangoft2-1.0-0 libharfbuzz-subset0 fontconfig \
        fonts-dejavu-core fonts-noto-core fonts-noto-cjk curl \
    && fc-cache -f \
    && rm -rf /var/lib/apt/lists/*

# HOME and the caches (Fontconfig, matplotlib) are in the data volume: the container may
# run under any UID (OpenShift), which has no home directory of its own.
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    HOME=/srv/hipstress/var/home \
    XDG_CACHE_HOME=/srv/hipstress/var/cache \
    XDG_CONFIG_HOME=/srv/hipstress/var/config \
    HIPSTRESS_ENVIRONMENT=production \
    HIPSTRESS_DATA_DIR=/srv/hipstress/var \
    HIPSTRESS_DATABASE_URL=sqlite:////srv/hipstress/var/hipstress.db

COPY --from=wheel /wheels /tmp/wheels
# Writable directories belong to group 0 with the owner's rights (chgrp 0, chmod g=u):
# OpenShift runs the container under an arbitrary UID whose group is 0.
RUN pip install /tmp/wheels/*.whl \
    && rm -rf /tmp/wheels \
    && useradd --system --uid 10001 --gid 0 --home-dir /srv/hipstress/var/home hipstress \
    && mkdir -p /srv/hipstress/var/home /srv/hipstress/var/cache /srv/hipstress/var/config \
    && chown -R 10001:0 /srv/hipstress \
    && chmod -R u=rwX,g=u,o= /srv/hipstress/var

WORKDIR /srv/hipstress
USER 10001:0
VOLUME ["/srv/hipstress/var"]
EXPOSE 8000
# Production refuses to start without HIPSTRESS_SECRET_KEY (>= 32 characters); pass it with
# -e or an env file. Production marks the session cookie Secure and sends HSTS: serve it
# behind HTTPS (a trial over plain HTTP: -e HIPSTRESS_COOKIE_SECURE=false). The first
# start writes the administrator's one-time password to /srv/hipstress/var/admin-password
# (0600; the log says so, never the password) unless HIPSTRESS_ADMIN_PASSWORD is set.
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8000/healthz || exit 1
CMD ["hipstress", "serve", "--host", "0.0.0.0", "--port", "8000"]
