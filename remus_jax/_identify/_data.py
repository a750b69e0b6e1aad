"""Logged runs in: a CSV file, a NetCDF file, an xarray Dataset or a mapping of columns,
checked and turned into a `Run` (docs/identification.md, "Data").

The columns (named in a header line): `t` (s), `x`, `y` (m, earth frame), `psi` (rad)
required; `u`, `v` (m/s, the body-frame velocity over ground, as a DVL in bottom lock
gives it), `r` (rad/s) and `rudder_deg` (the rudder angle, deg, positive turning to
port) optional; a 6-DOF log adds `z` (m, depth, positive down), `phi`, `theta` (rad),
`w` (m/s, over ground, body frame), `p`, `q` (rad/s) and `plane_deg` (the stern-plane
angle, deg), all optional here (a 6-DOF fit needs `z` and `theta`:
docs/identification.md, "The vertical plane (6-DOF)"). Bad data is refused with a
`ParameterError` naming the column and the rule, or repaired and counted (a row with NaN
in `t`, `x`, `y`, `psi`, `rudder_deg`, `z`, `phi`, `theta` or `plane_deg` is dropped;
NaN in `u`, `v`, `w`, `p`, `q` or `r` leaves that sample out of its channel), never
silently.
"""

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import equinox as eqx
import numpy as np

from .._errors import ParameterError
from .._results import Record

__all__ = ["Run", "read_run", "as_runs", "REQUIRED", "OPTIONAL", "OPTIONAL6", "MIN_ROWS", "TURNED_DEG"]

#: The columns a run must have, and those it may have.
REQUIRED = ("t", "x", "y", "psi")
OPTIONAL = ("u", "v", "r", "rudder_deg")
#: The 6-DOF columns a run may have: depth (m, positive down), roll and pitch (rad), the
#: heave velocity over ground (m/s, body frame), roll and pitch rates (rad/s) and the
#: stern-plane angle (deg).
OPTIONAL6 = ("z", "phi", "theta", "w", "p", "q", "plane_deg")
#: The columns whose NaN drops the row (the rest leave the sample out of their channel).
KEYED = REQUIRED + ("rudder_deg", "z", "phi", "theta", "plane_deg")
#: The largest |phi| and |theta| (rad) a log in radians can hold: pi (a roll angle) and
#: pi/2 (a pitch angle, zyx Euler angles); beyond them the column is in degrees.
ANGLE_LIMITS = {"phi": np.pi, "theta": np.pi / 2}
#: The rate of each 6-DOF angle that tells degrees from radians (`_rate_scale`).
ANGLE_RATES = {"phi": "p", "theta": "q"}
#: The fewest rows (after NaN rows are dropped) a run may have.
MIN_ROWS = 10
#: A run without a rudder column whose heading spans more than this (deg) turned: refused.
TURNED_DEG = 10.0
#: Without a yaw-rate column, a heading range beyond this (rad: three turns) is taken for
#: degrees and refused.
DEGREES_RANGE = 6.0 * np.pi
#: With one, the heading's rate over the logged r (least squares; 1 in rad, 57.3 in
#: degrees) beyond this is taken for degrees and refused.
DEGREES_RATE = 10.0


def _rate_scale(t, psi, r):
    """The least-squares factor k of d psi/dt = k r over the rows where both are finite, or
    None without an r column or when the vehicle hardly turned (|r| <= 1e-3 rad/s)."""
    if r is None:
        return None
    rate = np.gradient(psi, t)
    ok = np.isfinite(rate) & np.isfinite(r)
    if not np.any(ok) or np.max(np.abs(r[ok])) <= 1e-3:
        return None
    return float(np.dot(rate[ok], r[ok]) / np.dot(r[ok], r[ok]))


class Run(Record):
    """One logged run, checked (`remus_jax.read_run`; docs/identification.md, "Data").

    **Arguments** (its fields): `t` (n,) times (s, strictly increasing); `x`, `y` (n,)
    earth-frame position (m); `psi` (n,) heading (rad, unwrapped: continuous across
    +-pi); `u`, `v` (n,) body-frame velocity over ground (m/s) and `r` (n,) yaw rate
    (rad/s), each None where the log has no such column and NaN at a sample the log
    lacks; `rudder` (n,) the rudder angle (rad; zeros for a straight run logged without
    one); the 6-DOF channels, each None where the log has no such column: `z` depth (m,
    positive down), `phi`, `theta` roll and pitch (rad), `w` heave velocity over ground
    (m/s, body frame; NaN at a sample the log lacks), `p`, `q` roll and pitch rates
    (rad/s; likewise), `planes` the stern-plane angle (rad); `source` where it came
    from; `dropped` the number of rows dropped for NaN; `notes` what was repaired or assumed, in sentences.
    """

    t: Any
    x: Any
    y: Any
    psi: Any
    u: Any
    v: Any
    r: Any
    rudder: Any
    z: Any = None
    phi: Any = None
    theta: Any = None
    w: Any = None
    p: Any = None
    q: Any = None
    planes: Any = None
    source: str = eqx.field(static=True, default="<data>")
    dropped: int = eqx.field(static=True, default=0)
    notes: tuple = eqx.field(static=True, default=())

    @property
    def duration(self) -> float:
        """The run's length in time (s)."""
        return float(self.t[-1] - self.t[0])


def read_run(source, *, name: str | None = None) -> Run:
    """A logged run, read and checked (docs/identification.md, "Data").

    **Arguments:** `source` a path to a CSV file (a header line naming the columns, then
    one row per sample) or a NetCDF file (`.nc`, read with xarray), an `xarray.Dataset`,
    or a mapping of column name to a 1-D array; the columns `t` (s), `x`, `y` (m), `psi`
    (rad) required, `u`, `v` (m/s, body-frame velocity over ground), `r` (rad/s),
    `rudder_deg` (deg) optional, and the 6-DOF ones `z` (m, depth), `phi`, `theta` (rad),
    `w` (m/s), `p`, `q` (rad/s), `plane_deg` (deg) optional; others ignored (named in
    `notes`); `name` what errors and notes call it (default the path, or "<data>").

    **Returns:** a `Run` (numpy float64 arrays). Refused with a `ParameterError` naming
    the column: a required column missing; columns of unequal length or not numbers;
    fewer than 10 rows; times not strictly increasing (unsorted or repeated); a heading
    that looks like degrees (its rate about 57 times the logged r, or without r a range of
    more than 6 pi); a roll or pitch that looks like degrees (beyond +-pi, +-pi/2 rad, or
    its rate about 57 times the logged p, q); a rudder or stern plane beyond +-90 deg; no
    rudder column although the heading spans more than 10 deg. Rows with NaN in `t`,
    `x`, `y`, `psi`, `rudder_deg`, `z`, `phi`, `theta` or `plane_deg` are dropped and
    counted (`Run.dropped`).
    """
    columns, label = _columns(source)
    return _checked(columns, name or label)


def as_runs(runs) -> list[Run]:
    """`runs` (one run or a list of them, each a `Run` or what `read_run` reads) as a
    list of `Run`s, at least one."""
    if isinstance(runs, (Run, str, Path, Mapping)) or hasattr(runs, "data_vars"):
        runs = [runs]
    try:
        runs = list(runs)
    except TypeError:
        raise ParameterError("runs", "must be a run (remus_jax.read_run, a path, an xarray Dataset or a mapping of "
                             "columns) or a list of them", type(runs).__name__) from None
    if not runs:
        raise ParameterError("runs", "must hold at least one run")
    return [r if isinstance(r, Run) else read_run(r) for r in runs]


def _columns(source) -> tuple[dict, str]:
    """The columns of `source` as numpy arrays, and a label for messages."""
    if isinstance(source, (str, Path)):
        path = Path(source)
        if not path.is_file():
            raise ParameterError("path", "no such file", str(path))
        if path.suffix.lower() == ".csv":
            return _read_csv(path), str(path)
        if path.suffix.lower() in (".nc", ".nc4", ".netcdf"):
            import xarray

            with xarray.open_dataset(path) as ds:
                return _from_dataset(ds.load()), str(path)
        raise ParameterError("path", "must be a .csv file or a NetCDF (.nc) file", str(path))
    if hasattr(source, "data_vars"):  # an xarray Dataset
        return _from_dataset(source), "<dataset>"
    if isinstance(source, Mapping):
        return {str(k): v for k, v in source.items()}, "<data>"
    raise ParameterError("run", "must be a path, an xarray Dataset or a mapping of columns", type(source).__name__)


def _from_dataset(ds) -> dict:
    names = list(ds.data_vars) + [c for c in ds.coords if c not in ds.data_vars]
    return {str(k): np.asarray(ds[k].values) for k in names}


def _read_csv(path: Path) -> dict:
    with open(path, newline="") as f:
        rows = [row for row in csv.reader(f) if row and any(cell.strip() for cell in row)]
    if not rows:
        raise ParameterError("path", "is empty: a header line naming the columns (t, x, y, psi, ...) is needed",
                             str(path))
    header = [h.strip() for h in rows[0]]
    data = rows[1:]
    values = np.full((len(data), len(header)), np.nan)
    for i, row in enumerate(data):
        if len(row) != len(header):
            raise ParameterError("path", f"row {i + 1} has {len(row)} values and the header {len(header)} columns",
                                 str(path))
        for j, cell in enumerate(row):
            cell = cell.strip()
            if cell == "" or cell.lower() in ("nan", "na"):
                continue
            try:
                values[i, j] = float(cell)
            except ValueError:
                raise ParameterError(header[j], f"must be numbers (row {i + 1} holds {cell!r})") from None
    return {h: values[:, j] for j, h in enumerate(header)}


def _numbers(name: str, value) -> np.ndarray:
    a = np.asarray(value)
    if a.dtype.kind not in "fiu" or a.ndim != 1:
        raise ParameterError(name, "must be a 1-D column of numbers", f"{a.dtype.name} of shape {a.shape}")
    return a.astype(np.float64)


def _checked(columns: dict, label: str) -> Run:
    missing = [c for c in REQUIRED if c not in columns]
    if missing:
        raise ParameterError(", ".join(missing), f"missing in {label}: a run needs the columns t (s), x, y (m), "
                             "psi (rad)")
    present = [c for c in REQUIRED + OPTIONAL + OPTIONAL6 if c in columns]
    cols = {c: _numbers(c, columns[c]) for c in present}
    lengths = {c: len(a) for c, a in cols.items()}
    if len(set(lengths.values())) != 1:
        raise ParameterError(", ".join(present), "must all have the same length", lengths)
    notes = []
    ignored = [c for c in columns if c not in present]
    if ignored:
        notes.append(f"{label}: columns ignored: {', '.join(ignored)}")
    keyed = [c for c in KEYED if c in cols]
    bad = np.zeros(lengths["t"], dtype=bool)
    for c in keyed:
        bad |= ~np.isfinite(cols[c])
    rows = np.flatnonzero(~bad)
    dropped = int(bad.sum())
    if dropped:
        notes.append(f"{label}: {dropped} row(s) with NaN in {', '.join(keyed)} dropped")
    cols = {c: a[rows] for c, a in cols.items()}
    if rows.size < MIN_ROWS:
        raise ParameterError("t", f"{label} has {rows.size} usable rows: a run needs at least {MIN_ROWS}")
    t = cols["t"]
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0])
        what = "repeated" if steps[i] == 0 else "unsorted"
        raise ParameterError("t", f"must be strictly increasing ({what} in {label}: row {rows[i + 1] + 1} has t = "
                             f"{t[i + 1]:g} after {t[i]:g}); sort the log and drop repeated times")
    psi = cols["psi"]
    scale = _rate_scale(t, psi, cols.get("r"))
    span = float(np.max(psi) - np.min(psi))
    if (scale is not None and scale > DEGREES_RATE) or (scale is None and span > DEGREES_RANGE):
        why = (f"its rate is {scale:.3g} times the yaw rate r" if scale is not None else
               f"its range in {label} is {span:.4g}, more than 6 pi rad (three turns), and there is no r column to "
               "tell a long turn from degrees")
        raise ParameterError("psi", f"looks like degrees: {why} ({label}); give psi in rad (numpy.deg2rad)")
    psi = np.unwrap(psi)
    for c, limit in ANGLE_LIMITS.items():
        if c not in cols:
            continue
        scale = _rate_scale(t, cols[c], cols.get(ANGLE_RATES[c]))
        largest = float(np.max(np.abs(cols[c])))
        if (scale is not None and scale > DEGREES_RATE) or largest > limit:
            why = (f"its rate is {scale:.3g} times the rate {ANGLE_RATES[c]}" if scale is not None and
                   scale > DEGREES_RATE else f"it reaches {largest:.4g}, beyond {limit:.4g} rad")
            raise ParameterError(c, f"looks like degrees: {why} ({label}); give {c} in rad (numpy.deg2rad)")
    for c in ("u", "v", "r", "w", "p", "q"):
        n_nan = int(np.sum(~np.isfinite(cols[c]))) if c in cols else 0
        if n_nan:
            notes.append(f"{label}: {n_nan} sample(s) of {c} missing (left out of that channel)")
    fins = {}
    for c, what in (("rudder_deg", "a rudder angle"), ("plane_deg", "a stern-plane angle")):
        if c in cols:
            if np.any(np.abs(cols[c]) > 90.0):
                raise ParameterError(c, f"must be within +-90 deg ({what} in deg; {label})",
                                     float(np.max(np.abs(cols[c]))))
            fins[c] = np.deg2rad(cols[c])
    if "rudder_deg" in cols:
        rudder = fins["rudder_deg"]
    else:
        turned = float(np.degrees(np.max(psi) - np.min(psi)))
        if turned > TURNED_DEG:
            raise ParameterError("rudder_deg", f"missing in {label}: the heading spans {turned:.3g} deg, so the run "
                                 "turned, and the rudder angle that turned it is the model's input")
        rudder = np.zeros_like(t)
        notes.append(f"{label}: no rudder column; the run is straight, rudder taken as 0")
    return Run(t=t, x=cols["x"], y=cols["y"], psi=psi, u=cols.get("u"), v=cols.get("v"), r=cols.get("r"),
               rudder=rudder, z=cols.get("z"), phi=cols.get("phi"), theta=cols.get("theta"), w=cols.get("w"),
               p=cols.get("p"), q=cols.get("q"), planes=fins.get("plane_deg"), source=label, dropped=dropped,
               notes=tuple(notes))
