# The lab deployment: PostgreSQL, the API, and worker hosts that scale:
#   docker compose up --build --scale worker=4
# Settings are BENCH_* environment variables (README, "Configuration").  The API and every worker
# migrate the database on start; concurrent migrations wait on a PostgreSQL advisory lock.
# The database password has no default: compose refuses to start without BENCH_DB_PASSWORD (in the
# environment or a .env file beside this one), so no deployment runs on a password everyone knows.
# It goes into a URL as it is: letters and digits (openssl rand -hex 24) need no escaping.
x-bench: &bench
  build: .
  image: bearing-bench:latest
  restart: unless-stopped
  depends_on:
    db:
      condition: service_healthy
  environment: &bench-environment
    BENCH_DATABASE_URL: postgresql+psycopg://bench:${BENCH_DB_PASSWORD:?set BENCH_DB_PASSWORD to the database password}@db:5432/bench
    BENCH_LOG_FORMAT: json
    BENCH_LEASE_SECONDS: "30"
    BENCH_JOB_TIME_LIMIT: "3600"

services:
  db:
    image: postgres:15
    restart: unless-stopped
    environment:
      POSTGRES_USER: bench
      POSTGRES_PASSWORD: ${BENCH_DB_PASSWORD:?set BENCH_DB_PASSWORD to the database password}
      POSTGRES_DB: bench
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U bench -d bench"]
      interval: 5s
      timeout: 3s
      retries: 20

  api:
    <<: *bench
    command: ["bench", "serve", "--no-workers", "--host", "0.0.0.0", "--port", "8000"]
    ports:
      - "8000:8000"

  worker:
    <<: *bench
    # One process per container: scale with --scale worker=N.  The container's host name is the
    # host part of its worker identity.
    command: ["bench", "worker", "--concurrency", "1"]
    # SIGTERM makes a worker hand its job back between chunks; give it time before SIGKILL.
    stop_grace_period: 60s
    healthcheck:
      disable: true

volumes:
  pgdata:
