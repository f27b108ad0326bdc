"""Kept for old imports: `hebbx check` lives in hebbx.store.check."""

from hebbx.store.check import (  # noqa: F401
    LISTED_JOBS,
    Checked,
    StoreCheck,
    check_store,
    folder_lines,
)
