"""The result database: tables, engine and sessions."""
