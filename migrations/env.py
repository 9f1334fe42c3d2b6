"""Alembic environment: the project's models, batch mode for SQLite's limited ALTER TABLE.

On PostgreSQL the migration holds an advisory lock for its transaction, so that an API and worker
hosts starting together migrate one after the other (the others then find nothing to do).  SQLite
gets the same from its BEGIN IMMEDIATE write lock.

On SQLite, foreign keys are off while migrating and checked afterwards: a batch migration
recreates a table (copy, drop the old one, rename), and with them on, dropping the old ``jobs``
deleted every result through ON DELETE CASCADE (migration 0003 did, upgrading a populated
database).  The pragma has no effect inside a transaction, hence before one begins.
"""

from alembic import context

from app.core.config import get_settings
from app.store.db import WRITE, make_engine
from app.store.models import Base

MIGRATION_LOCK = 0x62656E6368  # "bench": the advisory lock key of migrations
config = context.config
url = config.get_main_option("sqlalchemy.url") or get_settings().database_url


def run_migrations_offline() -> None:
    context.configure(url=url, target_metadata=Base.metadata, literal_binds=True, render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    engine = make_engine(url)
    with engine.connect() as connection:
        sqlite = connection.dialect.name == "sqlite"
        if sqlite:  # on the driver's connection: SQLAlchemy's would begin a transaction first
            connection.connection.driver_connection.execute("PRAGMA foreign_keys=OFF")
        connection = connection.execution_options(**WRITE)
        context.configure(connection=connection, target_metadata=Base.metadata, render_as_batch=True)
        with context.begin_transaction():
            if connection.dialect.name == "postgresql":
                connection.exec_driver_sql(f"SELECT pg_advisory_xact_lock({MIGRATION_LOCK})")
            context.run_migrations()
            if sqlite:
                broken = connection.exec_driver_sql("PRAGMA foreign_key_check").fetchall()
                if broken:
                    raise RuntimeError(f"the migration left rows without their parent: {broken[:5]}")
    engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
