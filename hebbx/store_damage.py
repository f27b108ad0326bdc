"""Kept for old imports: the damage records and checks live in hebbx.store.damage."""

from hebbx.store.damage import (  # noqa: F401
    Damage,
    DamagedData,
    describe,
    first_line,
    job_row_counts,
    left_out_note,
    listed_without_file,
    repair_command,
    row_count_errors,
    rows_said,
)
