"""Training logs: a local `metrics.json` (a list of rows, which `dvc plots` reads) and, optionally, Weights &
Biases in offline or online mode. W&B is disabled by default and never needed: nothing here needs the network."""

from __future__ import annotations

import logging
from pathlib import Path

from vkt_core.records import read_rows, write_record

log = logging.getLogger(__name__)
_TEMPORARY = ".metrics.*.json"  # atomic_write's temporary files of metrics.json (MetricsLog.log)


class MetricsLog:
    def __init__(self, run: Path, wandb_mode: str = "disabled", config: dict | None = None, resume_step: int = 0):
        self.path = run / "metrics.json"
        rows = read_rows(self.path) if self.path.is_file() else []
        self.rows = [r for r in rows if r["step"] <= resume_step]  # rows after the checkpoint are redone
        self._wandb = None
        if wandb_mode != "disabled":
            try:
                import wandb
            except ImportError as err:
                raise ValueError(
                    f"wandb={wandb_mode!r} needs the wandb package: pip install 'vkt-train[wandb]'"
                ) from err
            self._wandb = wandb.init(dir=str(run), mode=wandb_mode, config=config or {}, resume="allow", id=run.name)

    def log(self, row: dict) -> None:
        self.rows.append(row)
        if self._wandb is not None:
            self._wandb.log(row, step=row["step"])
        write_record(self.path, self.rows, indent=None)

    def close(self) -> None:
        if self._wandb is not None:
            self._wandb.finish()


def remove_temporary_files(run: Path) -> list[Path]:
    """Delete the temporary files of metrics writes that a kill interrupted (call it before any run logs)."""
    removed = sorted(p for p in Path(run).glob(_TEMPORARY) if p.is_file())
    for path in removed:
        path.unlink()
        log.info("removed %s, left by an interrupted metrics write", path)
    return removed


def discard_metrics(run: Path) -> None:
    """Delete the run's metrics.json (a fresh start on request)."""
    (Path(run) / "metrics.json").unlink(missing_ok=True)
