"""Where trained models are cached: ``$JFTO_CACHE``, else ``~/.cache/jfto_drake``.

A module of its own, importing nothing heavy, so the CLI can check that the cache is
writable before torch or Drake is loaded.
"""
from __future__ import annotations

import os
from pathlib import Path


def default_cache_dir() -> Path:
    return Path(os.environ.get("JFTO_CACHE", Path.home() / ".cache" / "jfto_drake"))
