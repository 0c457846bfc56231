"""The run's scalar log: TorchRL's logger under ``log/``, one CSV per scalar in
``log/dqn/scalars/<name>.csv`` with ``step,value`` rows (step = episode number).

A resumed run first truncates the CSVs to its checkpoint's episode counter, so a
run that was killed and resumed logs every episode exactly once.
"""

from __future__ import annotations

from pathlib import Path

from torchrl.record.loggers import CSVLogger, TensorboardLogger

from mjnav.errors import MjnavError
from mjnav.io import write_bytes_atomic

EXPERIMENT = "dqn"
"""TorchRL experiment name: the folder under ``log/``."""


def scalars_dir(log_dir: "str | Path") -> Path:
    """Folder of the CSV scalars under a run's ``log/`` folder."""
    return Path(log_dir) / EXPERIMENT / "scalars"


def make_logger(kind: str, log_dir: "str | Path"):
    """TorchRL ``CSVLogger``, or ``TensorboardLogger`` (kind ``tensorboard``) writing into ``log_dir``."""
    if kind == "tensorboard":
        try:
            return TensorboardLogger(exp_name=EXPERIMENT, log_dir=str(log_dir))
        except ImportError:  # tensorboard is optional, imported by the logger's constructor
            raise MjnavError("logger 'tensorboard' needs the tensorboard package; use --logger csv") from None
    return CSVLogger(exp_name=EXPERIMENT, log_dir=str(log_dir))


def truncate_scalar_logs(log_dir: "str | Path", last_step: int) -> None:
    """Keep only CSV rows with step <= ``last_step`` (and drop a half-written last line)."""
    scalars = scalars_dir(log_dir)
    if not scalars.is_dir():
        return
    for csv_path in scalars.rglob("*.csv"):
        kept = []
        for line in csv_path.read_text().splitlines():
            parts = line.split(",")
            try:
                if len(parts) == 2 and int(parts[0]) <= last_step:
                    float(parts[1])
                    kept.append(line)
            except ValueError:
                continue
        write_bytes_atomic(csv_path, "".join(f"{line}\n" for line in kept).encode())


def read_scalar_log(run_dir: "str | Path", name: str) -> list[tuple[int, float]]:
    """(step, value) rows of one scalar of a run's CSV log."""
    rows = []
    for line in (scalars_dir(Path(run_dir) / "log") / f"{name}.csv").read_text().splitlines():
        step, value = line.split(",")
        rows.append((int(step), float(value)))
    return rows
