"""Output folders that appear whole or not at all."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np


@contextlib.contextmanager
def atomic_folder(target: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``target``; move it into place only on success.

    On any error the temporary folder is removed and an existing ``target`` is left as
    it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    # mkdtemp makes a private (0700) folder; give the result the usual mode for new folders
    umask = os.umask(0)
    os.umask(umask)
    staging.chmod(0o777 & ~umask)
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if target.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
        old.rmdir()
        target.rename(old)
        staging.rename(target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        staging.rename(target)


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating | float):
        value = float(value)
        return value if np.isfinite(value) else None
    return value


def write_json(path: str | Path, data: dict[str, Any]) -> None:
    """JSON with NaN/inf written as null (JSON has no NaN)."""
    Path(path).write_text(json.dumps(_jsonable(data), indent=2) + "\n")


def write_run(flight, folder: str | Path, plots: bool = True, plan=None, extra=None) -> Path:
    """Write a flight's files: telemetry.csv, summary.json, scenario.toml and Figure 3;
    with a ``plan`` (mav2d.planning.Plan) also plan.json, plan.png and summary's "plan";
    ``extra(staging_folder)``, if given, adds more inside the same atomic folder."""
    with atomic_folder(folder) as staging:
        flight.write_telemetry(staging / "telemetry.csv")
        summary = flight.summary()
        if plan is not None:
            summary["plan"] = plan.to_dict()
            write_json(staging / "plan.json", summary["plan"])
        write_json(staging / "summary.json", summary)
        (staging / "scenario.toml").write_text(flight.scenario.to_toml())
        if plots:
            from .plots import save_figures

            save_figures(flight, staging)
            if plan is not None:
                from .plan_figures import save_plan_figure

                save_plan_figure(plan, staging / "plan.png", flight)
        if extra is not None:
            extra(staging)
    return Path(folder)
