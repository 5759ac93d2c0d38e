"""Measured data for calibration: :class:`Observation` and the CSV reader.

An observation is one measured radius [mm], heater-plane temperature [°C], profile maximum [°C]
or curvature [1/m], at a time [s] under a heater schedule or at steady state.  Its weight in the
fit is ``1 / sigma`` (see :data:`DEFAULT_SIGMA`); the residuals are described in
:mod:`plant.calibration`.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from .scene import Schedule

__all__ = ["DEFAULT_SIGMA", "QUANTITIES", "Observation", "Quantity", "read_observations_csv"]

Quantity = Literal["radius_mm", "T_heater", "T_max", "curvature"]
QUANTITIES: tuple[str, ...] = ("radius_mm", "T_heater", "T_max", "curvature")
DEFAULT_SIGMA: dict[str, float] = {
    "radius_mm": 0.01,  # relative [-]
    "T_heater": 0.5,  # [K]
    "T_max": 0.5,  # [K]
    "curvature": 1.0,  # [1/m]
}


@dataclass(frozen=True)
class Observation:
    """One measured value.

    Attributes
    ----------
    quantity : {"radius_mm", "T_heater", "T_max", "curvature"}
        What was measured: radius magnitude [mm], heater-plane temperature [°C], maximum
        temperature over the thickness [°C] or curvature [1/m].
    time : float or "steady"
        Time since heating started [s] (≥ 0), or ``"steady"`` for the steady state of constant
        heating at ``heater.power`` (the schedule is then ignored).
    value : float
        Measured value in the unit of ``quantity``.
    sigma : float or None
        1-σ uncertainty: relative [-] for the radius, [K] for temperatures, [1/m] for curvature;
        ``None`` uses :data:`DEFAULT_SIGMA`.  The weight of the datum is ``1 / sigma``.
    schedule : Schedule or None
        Heater schedule under which the datum was taken; ``None`` means the scene's schedule.
    label : str
        Name used in reports.
    """

    quantity: Quantity
    time: float | Literal["steady"]
    value: float
    sigma: float | None = None
    schedule: Schedule | None = None
    label: str = ""

    def __post_init__(self) -> None:
        if self.quantity not in QUANTITIES:
            raise ValueError(
                f"Observation.quantity: unknown {self.quantity!r} "
                f"(allowed: {', '.join(QUANTITIES)})"
            )
        if self.time != "steady":
            if isinstance(self.time, bool) or not isinstance(self.time, int | float):
                raise ValueError(
                    f"Observation.time: expected seconds or 'steady', got {self.time!r}"
                )
            if not (math.isfinite(self.time) and self.time >= 0):
                raise ValueError(f"Observation.time: must be finite and >= 0, got {self.time!r}")
            object.__setattr__(self, "time", float(self.time))
        if not math.isfinite(self.value):
            raise ValueError(f"Observation.value: must be finite, got {self.value!r}")
        if self.quantity == "radius_mm" and not self.value > 0:
            raise ValueError(f"Observation.value: a radius must be > 0 mm, got {self.value!r}")
        if self.sigma is not None and not (math.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"Observation.sigma: must be finite and > 0, got {self.sigma!r}")
        if self.schedule is not None and not isinstance(self.schedule, Schedule):
            raise ValueError(
                f"Observation.schedule: expected a plant.scene.Schedule, got {self.schedule!r}"
            )

    @property
    def weight(self) -> float:
        """1 / sigma (see :attr:`sigma` for the units)."""
        return 1.0 / self.uncertainty

    @property
    def uncertainty(self) -> float:
        """The effective sigma (given or default)."""
        return DEFAULT_SIGMA[self.quantity] if self.sigma is None else float(self.sigma)

    @property
    def name(self) -> str:
        """``label`` or a generated ``quantity@time`` name."""
        if self.label:
            return self.label
        when = "steady" if self.time == "steady" else f"{self.time:g}s"
        return f"{self.quantity}@{when}"


def _csv_number(text: str, where: str, column: str) -> float:
    """A finite number from one CSV cell (ValueError naming file, line and column otherwise)."""
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: column {column!r}: not a number: {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: column {column!r}: must be finite, got {text!r}")
    return value


def _data_lines(file: Path) -> list[tuple[int, list[str]]]:
    """(line number, cells) of every line that is neither blank nor a ``#`` comment."""
    with file.open(newline="", encoding="utf-8") as handle:
        return [
            (number, row)
            for number, row in enumerate(csv.reader(handle), start=1)
            if row and any(cell.strip() for cell in row) and not row[0].lstrip().startswith("#")
        ]


def _quantity_columns(where: str, header: list[str], quantity: str | None) -> list[str]:
    """The quantity columns to read, after checking the header (``where`` = ``file:line``)."""
    allowed = {"time", "sigma", *QUANTITIES}
    for column in header:
        if column not in allowed:
            raise ValueError(
                f"{where}: unknown column {column!r} "
                f"(allowed: time, {', '.join(QUANTITIES)}, sigma)"
            )
    if len(set(header)) != len(header):
        raise ValueError(f"{where}: duplicate column names in {header!r}")
    if "time" not in header:
        raise ValueError(f"{where}: missing column 'time'")
    present = [q for q in QUANTITIES if q in header]
    if quantity is not None:
        if quantity not in QUANTITIES:
            raise ValueError(f"quantity: unknown {quantity!r} (allowed: {', '.join(QUANTITIES)})")
        if quantity not in header:
            raise ValueError(f"{where}: no column {quantity!r} (header {header!r})")
        present = [quantity]
    if not present:
        raise ValueError(f"{where}: no quantity column (one of {', '.join(QUANTITIES)})")
    if "sigma" in header and len(present) > 1:
        raise ValueError(
            f"{where}: a 'sigma' column needs exactly one quantity column, got {present!r}"
        )
    return present


def _row_observations(
    where: str,
    record: dict[str, str],
    present: list[str],
    schedule: Schedule | None,
    sigma: float | None,
    label: str,
) -> list[Observation]:
    """The observations of one data row (``record``: column → cell text)."""
    for column, text in record.items():
        if text == "":
            raise ValueError(f"{where}: column {column!r} is empty")
    t_text = record["time"]
    t: float | Literal["steady"]
    if t_text.lower() == "steady":
        t = "steady"
    else:
        t = _csv_number(t_text, where, "time")
        if t < 0:
            raise ValueError(f"{where}: column 'time': negative time {t_text!r} s")
    row_sigma = sigma
    if "sigma" in record:
        row_sigma = _csv_number(record["sigma"], where, "sigma")
        if not row_sigma > 0:
            raise ValueError(f"{where}: column 'sigma': must be > 0, got {record['sigma']!r}")
    out: list[Observation] = []
    for q in present:
        value = _csv_number(record[q], where, q)
        if q == "radius_mm" and not value > 0:
            raise ValueError(f"{where}: column {q!r}: a radius must be > 0, got {record[q]!r}")
        out.append(Observation(q, t, value, row_sigma, schedule, label))  # type: ignore[arg-type]
    return out


def read_observations_csv(
    path: str | Path,
    quantity: Quantity | None = None,
    schedule: Schedule | None = None,
    sigma: float | None = None,
) -> list[Observation]:
    """Read samples ``time, radius_mm`` (or ``T_heater``, ``T_max``, ``curvature``) from a CSV file.

    The first non-comment line is the header; lines starting with ``#`` and blank lines are
    skipped.  Columns: ``time`` [s] (a number ≥ 0 or the word ``steady``), one or more quantity
    columns named as in :data:`QUANTITIES` (the header selects the quantity), and optionally
    ``sigma`` (only with a single quantity column).  Every cell must be filled.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    quantity : str, optional
        Read only this quantity column (it must be present); default all quantity columns.
    schedule : Schedule, optional
        Heater schedule of the experiment (default: the scene's, at calibration time).
    sigma : float, optional
        Uncertainty for every sample (relative for radius, K for temperatures); a ``sigma`` column
        takes precedence.  Default :data:`DEFAULT_SIGMA`.

    Returns
    -------
    list of Observation
        In file order, labelled ``"<file>:<line>"``.

    Raises
    ------
    ValueError
        Naming the file, line and column: unknown or missing columns, a wrong number of cells,
        non-numeric, NaN or infinite values, negative times, non-positive radii or sigmas, or no
        data rows.
    """
    file = Path(path)
    rows = _data_lines(file)
    if not rows:
        raise ValueError(f"{file}: no header line")
    header_line, header_raw = rows[0]
    header = [cell.strip() for cell in header_raw]
    present = _quantity_columns(f"{file}:{header_line}", header, quantity)
    out: list[Observation] = []
    for number, raw in rows[1:]:
        where = f"{file}:{number}"
        cells = [cell.strip() for cell in raw]
        if len(cells) != len(header):
            raise ValueError(f"{where}: {len(cells)} cells for {len(header)} columns {header!r}")
        record = dict(zip(header, cells, strict=True))
        out += _row_observations(where, record, present, schedule, sigma, f"{file.name}:{number}")
    if not out:
        raise ValueError(f"{file}: no data rows after the header")
    return out
