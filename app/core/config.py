"""Settings read from the environment (prefix ``BENCH_``), with the defaults a lab would expect."""

from functools import lru_cache

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="BENCH_", extra="ignore")

    max_samples_per_channel: int = Field(
        1_000_000,
        gt=0,
        description="Cap on recorded samples per channel, (duration - record_from) x sample_rate "
        "(default: 10 s at 100 kHz).",
    )
    max_simulated_seconds: float = Field(
        60.0, gt=0, description="Cap on the total simulated time of one scenario, in s."
    )
    max_defects: int = Field(64, gt=0, description="Cap on the number of defects in one scenario.")
    database_url: str = Field(
        "sqlite:///var/bench.db",
        description="SQLAlchemy URL of the result database (SQLite file by default; PostgreSQL later).",
    )
    lease_seconds: float = Field(30.0, gt=0, description="A running job's lease, renewed by heartbeats, s.")
    max_attempts: int = Field(3, gt=0, description="Runs of a job before it fails for good.")
    max_request_bytes: int = Field(1_000_000, gt=0, description="Largest job submission body, bytes (413 above).")
    max_queued_per_key: int = Field(10_000, gt=0, description="Queued jobs one API key may have (429 above).")


@lru_cache
def get_settings() -> Settings:
    return Settings()
