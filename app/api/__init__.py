"""The HTTP service (FastAPI): thin routes over the queue and store functions."""
