"""A study's runs as one tidy table: one row per run, CSV or Parquet, the same columns.

Columns, in order: ``study``, ``arm``, ``stratum``, ``config_id``, ``seed``; every
:class:`~cartpos.config.TrainConfig` field except the seed (``voltages`` as a comma list, V);
then every scalar metric of :mod:`cartpos.study.measure`, sorted by name (list-valued ones,
such as ``steady_positions``, and the arrays stay in the store). A metric a run lacks is empty.
Parquet needs pyarrow (``pip install 'cartpos[parquet]'``).
"""

from __future__ import annotations

import io
from pathlib import Path

import pandas as pd

from cartpos.config import VARIANT_DEFAULTS
from cartpos.errors import ConfigError
from cartpos.io import write_bytes, write_csv
from cartpos.study.measure import LIST_METRICS
from cartpos.study.results import load_cells
from cartpos.study.spec import FIELD_TYPES, Study
from cartpos.study.store import open_reader

FORMATS: tuple[str, ...] = ("csv", "parquet")
"""Export formats."""


class MissingExtraError(ConfigError):
    """An optional dependency is not installed."""


def runs_frame(study: Study, store_path: Path | str) -> pd.DataFrame:
    """The tidy table of the study's stored runs (see the module docstring)."""
    store = open_reader(store_path)
    try:
        cells = load_cells(study, store)
    finally:
        if store is not None:
            store.close()
    records = []
    keys: set[str] = set()
    for runs in cells.values():
        for m in runs.metrics:
            keys.update(k for k in m if k not in LIST_METRICS)
    metric_cols = sorted(keys)
    config_cols = [f for f in FIELD_TYPES]
    for runs in cells.values():
        cell = runs.cell
        cfg = {**VARIANT_DEFAULTS, **cell.config.to_dict()}  # the record omits defaults
        cfg["voltages"] = ",".join(f"{v:g}" for v in cfg["voltages"])
        base = {"study": study.name, "arm": cell.arm, "stratum": cell.stratum,
                "config_id": cell.config_id}
        for seed, m in zip(runs.seeds.tolist(), runs.metrics, strict=True):
            rec = {**base, "seed": seed, **{c: cfg[c] for c in config_cols}}
            for k in metric_cols:
                v = m.get(k)
                rec[k] = float("nan") if v is None else (float(v) if isinstance(v, bool) else v)
            records.append(rec)
    columns = ["study", "arm", "stratum", "config_id", "seed", *config_cols, *metric_cols]
    frame = pd.DataFrame.from_records(records, columns=columns)
    for k in metric_cols:
        frame[k] = frame[k].astype(float)
    return frame


def export(study: Study, store_path: Path | str, fmt: str, out: Path | str) -> Path:
    """Write the tidy table as ``fmt`` (``csv`` or ``parquet``) to ``out``, atomically.

    Raises
    ------
    MissingExtraError
        For ``parquet`` without pyarrow.
    """
    if fmt not in FORMATS:
        raise ConfigError(f"unknown export format {fmt!r}; allowed: {', '.join(FORMATS)}")
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise MissingExtraError("--format parquet needs pyarrow: pip install "
                                    "'cartpos[parquet]'") from None
    out = Path(out)
    if out.is_dir():
        raise ConfigError(f"--out {str(out)!r} is a folder; give a file name")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {str(out)!r}: cannot create its folder ({exc.strerror})") \
            from None
    frame = runs_frame(study, store_path)
    if fmt == "csv":
        write_csv(out, frame)
    else:
        buf = io.BytesIO()
        frame.to_parquet(buf, engine="pyarrow", index=False)
        write_bytes(out, buf.getvalue())
    return out
