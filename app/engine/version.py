"""The engine's version, in a module of its own: the service reads it (result cache, datasets)
without loading numba or the kernels."""

# Bump whenever a change alters simulated numbers: results are cached and compared by it.
ENGINE_VERSION = "0.7.0"
