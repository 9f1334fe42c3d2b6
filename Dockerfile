# The bench service image: the API (`bench serve --no-workers`) or a worker host (`bench worker`),
# chosen by the command.  It installs with the Makefile's own `make install` (a .venv inside the
# image), without the test extras.
FROM python:3.11-slim

RUN apt-get update \
    && apt-get install -y --no-install-recommends make gcc \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /srv/bench
# The engine's numba cache and matplotlib's font cache need a writable home; the code stays read-only.
RUN useradd --create-home --uid 1000 bench && mkdir -p /var/cache/bench && chown bench /var/cache/bench
ENV NUMBA_CACHE_DIR=/var/cache/bench/numba \
    MPLCONFIGDIR=/var/cache/bench/matplotlib \
    PATH=/srv/bench/.venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    BENCH_LOG_FORMAT=json

COPY pyproject.toml README.md Makefile alembic.ini ./
COPY migrations ./migrations
COPY app ./app
RUN make install EXTRAS= PYTHON=python3.11

USER bench
# The compiled kernels into the image's cache: containers start warm (about 40 s at build).
RUN make kernels EXTRAS= PYTHON=python3.11
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2)" || exit 1
CMD ["bench", "serve", "--no-workers", "--host", "0.0.0.0", "--port", "8000"]
