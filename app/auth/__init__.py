"""API keys: created by ``bench keys create``, stored as SHA-256 hashes."""
