"""Completion webhooks of jobs and sweeps: Standard Webhooks signatures, delivery with retries."""

from typing import Annotated

from pydantic import Field, StringConstraints

CallbackUrl = Annotated[str, StringConstraints(pattern=r"^https?://[^\s]+$", max_length=2000), Field(
    description="POSTed once the job (or sweep) has finished, signed per Standard Webhooks")]
