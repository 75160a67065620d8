# syntax=docker/dockerfile:1
# stance-region HTTP service. Build: docker build -t stance-region .
# Run:   docker run --rm -p 8000:8000 -e WEB_CONCURRENCY=2 stance-region

# ---- stage 1: build the wheel ------------------------------------------------------------
FROM python:3.11-slim AS build
WORKDIR /src
RUN pip install --no-cache-dir build==1.2.2
COPY pyproject.toml README.md ./
COPY solver ./solver
COPY app ./app
# The runtime installs exactly this wheel with the plot extra, by a one-line requirements file.
RUN python -m build --wheel --outdir /dist \
    && echo "stance-region[plot] @ file://$(echo /dist/stance_region-*.whl)" > /dist/requirements.txt

# ---- stage 2: runtime --------------------------------------------------------------------
FROM python:3.11-slim AS runtime
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLCONFIGDIR=/tmp/matplotlib \
    WEB_CONCURRENCY=2 \
    PORT=8000
COPY --from=build /dist /dist
RUN pip install --no-cache-dir --requirement /dist/requirements.txt \
    && rm -rf /dist \
    && useradd --create-home --uid 10001 --shell /usr/sbin/nologin stance
USER 10001
WORKDIR /home/stance
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/healthz' % os.environ.get('PORT', '8000'), timeout=4)"]
# Workers come from WEB_CONCURRENCY (uvicorn reads it and replaces a worker that dies); STANCE_REGION_*
# variables set the service's limits. /metrics sums every worker through a per-run directory emptied at
# start (prometheus_client multiprocess mode); on SIGTERM requests in flight get 30 s to finish.
# The container listens on 0.0.0.0 so that a published port reaches it; outside Docker the default is 127.0.0.1.
CMD ["sh", "-c", "rm -rf /tmp/stance-region-metrics && mkdir -p /tmp/stance-region-metrics && export PROMETHEUS_MULTIPROC_DIR=/tmp/stance-region-metrics && exec uvicorn app.main:create_app --factory --host 0.0.0.0 --port \"${PORT}\" --no-server-header --timeout-graceful-shutdown 30"]
