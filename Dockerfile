# HIPSTRESS web application: docker build -t hipstress . && docker run -p 8000:8000 -e HIPSTRESS_SECRET_KEY=... -v hipstress-var:/srv/hipstress/var hipstress
FROM python:3.11-slim-bookworm

# WeasyPrint's system libraries (Pango, HarfBuzz) and a font for the PDF reports.
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        libpango-1.0-0 libpangoft2-1.0-0 libharfbuzz-subset0 fonts-dejavu-core curl \
    && rm -rf /var/lib/apt/lists/*

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    HIPSTRESS_ENVIRONMENT=production \
    HIPSTRESS_DATA_DIR=/srv/hipstress/var \
    HIPSTRESS_DATABASE_URL=sqlite:////srv/hipstress/var/hipstress.db

WORKDIR /srv/hipstress
# Dependencies first (cached layer), then the code. templates/ and static/ are found next
# to the app package, so the project is installed in place (editable).
COPY pyproject.toml README.md ./
COPY hipmodel ./hipmodel
COPY app ./app
COPY templates ./templates
COPY static ./static
# The model documentation that /help cites and /help/models shows.
COPY docs/models.md ./docs/models.md
COPY docs/figures ./docs/figures
COPY alembic.ini ./
RUN pip install -e . \
    && useradd --system --uid 10001 --home-dir /srv/hipstress hipstress \
    && mkdir -p /srv/hipstress/var \
    && chown -R hipstress:hipstress /srv/hipstress/var

USER hipstress
VOLUME ["/srv/hipstress/var"]
EXPOSE 8000
# Production refuses to start without HIPSTRESS_SECRET_KEY (>= 32 characters); pass it with
# -e or an env file. The first start prints the administrator's one-time password unless
# HIPSTRESS_ADMIN_PASSWORD is set.
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8000/healthz || exit 1
CMD ["hipstress", "serve", "--host", "0.0.0.0", "--port", "8000"]
