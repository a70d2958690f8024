"""JAX's persistent compilation cache, on request: compiled programs kept on disk, so a
second process that compiles the same program (the same solver, shapes and options)
loads it instead. The CLI's jobs turn it on by default (`cli_cache`); the library never
does so behind a user's back — `use_compilation_cache` is the one documented call."""

import os

#: The environment variable that turns the CLI's cache off (any non-empty value).
NO_CACHE_ENV = "JAXIK_NO_CACHE"


def default_cache_dir() -> str:
    """``$XDG_CACHE_HOME/jaxik/xla``, or ``~/.cache/jaxik/xla``: a per-user folder."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxik", "xla")


def use_compilation_cache(path: str | None = None) -> str:
    """Keep every compiled program that took 0.1 s or more in ``path`` (default
    `default_cache_dir`) and load it from there in later processes; returns the folder.
    Call it before the first solve. JAX's own settings (``jax_compilation_cache_dir``,
    ``jax_persistent_cache_min_compile_time_secs``) are what it sets."""
    import jax

    if path is not None and not isinstance(path, str | os.PathLike):
        raise TypeError(f"path must be a folder path, got {type(path).__name__}")
    folder = os.fspath(default_cache_dir() if path is None else path)
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise ValueError(
            f"cannot use {folder!r} as the compilation cache: {exc.strerror}"
        ) from None
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


def cli_cache(no_cache: bool) -> str | None:
    """The CLI's rule: the cache in `default_cache_dir` unless ``--no-cache`` or
    ``JAXIK_NO_CACHE`` says no (or the folder cannot be made: then none, and a warning)."""
    import sys

    if no_cache or os.environ.get(NO_CACHE_ENV):
        return None
    try:
        return use_compilation_cache()
    except ValueError as exc:
        print(f"jaxik: warning: {exc}; compiling without it", file=sys.stderr)
        return None
