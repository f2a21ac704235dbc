"""The table over an episode sweep's seeds: each seed's area and gauge figures, their means and 95 % intervals.

Read from the ``summary.json`` each seed's episode wrote into ``<out>/seed<N>/``; written as
``seeds_summary.md`` and ``seeds_summary.json`` beside the seed folders. The interval of a
figure is the 95 % percentile bootstrap of its mean over the seeds (policy.stats, seeded),
the same as the report's; a figure an episode left empty (None) is left out of its mean.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from models.errors import ConfigError
from models.outputs import atomic_write
from policy.stats import bootstrap_ci

FIGURES = (
    ("area_in_band", "area in band", "%", 100.0),
    ("area_below_target", "area below target", "%", 100.0),
    ("area_above_band", "area above band", "%", 100.0),
    ("worst_below_target_mm", "worst below target", "um", 1000.0),
    ("gauge_points_in_band", "gauge points in band", "%", 100.0),
    ("zones_overground", "zones over-ground", "", 1.0),
    ("zones", "zones", "", 1.0),
    ("passes", "passes", "", 1.0),
    ("wall_time_s", "wall time", "s", 1.0),
)
"""(summary.json key, name, unit shown, scale from the stored unit): shares 0-1 shown in %, mm in um."""
SUMMARY_NAME = "summary.json"
TABLE_NAME = "seeds_summary"


def read_seed_summary(folder: Path) -> dict:
    """The figures of one seed's ``summary.json`` (ConfigError naming the file if it is missing or bad)."""
    path = Path(folder) / SUMMARY_NAME
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"episode summary {str(path)!r} cannot be read: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"episode summary {str(path)!r} is not a JSON object")
    missing = [k for k, *_ in FIGURES if k not in data]
    if missing:
        raise ConfigError(f"episode summary {str(path)!r} lacks {', '.join(missing)}")
    out = {}
    for key, *_ in FIGURES:
        value = data[key]
        if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)):
            raise ConfigError(f"episode summary {str(path)!r}: {key} = {value!r} is not a number")
        out[key] = None if value is None else float(value)
    return out


def seeds_table(per_seed: dict[int, dict]) -> dict:
    """Mean and 95 % interval of every figure over the seeds.

    Args:
        per_seed: ``{seed: read_seed_summary(...)}``.

    Returns:
        ``{key: {"mean", "low", "high", "n"}}`` in the stored units (low/high None with fewer than 2 seeds).
    """
    out = {}
    for key, *_ in FIGURES:
        values = [s[key] for s in per_seed.values() if s[key] is not None]
        ci = bootstrap_ci(values, seed=0)
        finite = np.isfinite(ci.low) and np.isfinite(ci.high)
        out[key] = {
            "mean": float(ci.estimate) if values else None,
            "low": float(ci.low) if finite else None,
            "high": float(ci.high) if finite else None,
            "n": len(values),
        }
    return out


def _show(value: float | None, scale: float, unit: str, mean: bool = True) -> str:
    """A figure in its shown unit: seconds whole, shares and micrometres to 0.1, counts whole (means to 0.01)."""
    if value is None:
        return "n/a"
    digits = ".0f" if unit == "s" or (unit == "" and not mean) else ".2f" if unit == "" else ".1f"
    return f"{value * scale:{digits}}"


def format_seeds(per_seed: dict[int, dict], table: dict) -> str:
    """Markdown: the figures with their means and intervals, then one row per seed."""
    head = "| figure | mean | 95 % interval | seeds |\n|---|---|---|---|"
    lines = [f"# Episode sweep over {len(per_seed)} seeds", "", head]
    for key, name, unit, scale in FIGURES:
        t = table[key]
        low, high = _show(t["low"], scale, unit), _show(t["high"], scale, unit)
        interval = f"[{low}, {high}]" if t["low"] is not None else "n/a"
        label = f"{name} [{unit}]" if unit else name
        lines.append(f"| {label} | {_show(t['mean'], scale, unit)} | {interval} | {t['n']} |")
    cols = [f"{name} [{unit}]" if unit else name for _, name, unit, _ in FIGURES]
    lines += ["", "| seed | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for seed, s in per_seed.items():
        cells = [_show(s[key], scale, unit, mean=False) for key, _, unit, scale in FIGURES]
        lines.append(f"| {seed} | " + " | ".join(cells) + " |")
    lines += ["", "Intervals: 95 % percentile bootstrap of the mean over the seeds (10,000 resamples, seed 0)."]
    return "\n".join(lines) + "\n"


def write_seeds_summary(out_dir: Path, seeds: tuple[int, ...]) -> tuple[Path, Path, str]:
    """Read every seed's summary.json under ``out_dir`` and write the table as Markdown and JSON.

    Returns:
        (Markdown path, JSON path, the Markdown text).
    """
    out = Path(out_dir)
    per_seed = {s: read_seed_summary(out / f"seed{s}") for s in seeds}
    table = seeds_table(per_seed)
    text = format_seeds(per_seed, table)
    units = {
        key: {"unit": "share 0-1" if unit == "%" else "mm" if unit == "um" else unit or "count"}
        for key, _, unit, _ in FIGURES
    }
    data = {"seeds": list(seeds), "per_seed": {str(s): v for s, v in per_seed.items()}, "figures": table}
    data["units"] = units
    data["interval"] = "95 % percentile bootstrap of the mean over the seeds (policy.stats.bootstrap_ci, seed 0)"
    md = atomic_write(out / f"{TABLE_NAME}.md", lambda p: p.write_text(text))
    js = atomic_write(out / f"{TABLE_NAME}.json", lambda p: p.write_text(json.dumps(data, indent=1)))
    return md, js, text


__all__ = ["FIGURES", "format_seeds", "read_seed_summary", "seeds_table", "write_seeds_summary"]
