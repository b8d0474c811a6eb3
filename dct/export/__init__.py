"""Standard outputs of a run: long tables (parquet/csv) and TensorBoard scalars."""

from dct.export.tables import episode_columns, step_columns
from dct.export.tensorboard import export_tensorboard
from dct.export.write import FORMATS, export_tables, write_table
from dct.record.tensorboard import tensorboard_scalars, write_tensorboard

__all__ = [
    "FORMATS", "episode_columns", "export_tables", "export_tensorboard", "step_columns", "tensorboard_scalars", "write_table",
    "write_tensorboard",
]
