"""CCSDS Orbit Parameter Message (OPM, CCSDS 502.0-B-3), KVN form, of an od run's estimate: the
state at the initial event's epoch and its 6x6 covariance (the total: noise plus consider share),
ICRF, centred on the propagator's centre, read from the `od` block of summary.json.

Written through ccsds-ndm-py (module `ccsds_ndm`), which lays out and validates the KVN; read back
by `initial ... { state opm "od/estimate.opm" }` (stdlib/opm.py, interpreter/frontend/opm_state.py),
covariance included, which closes the loop: a scenario starts from what OD delivered.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import ccsds_ndm
import numpy as np

from mis import __version__
from mis.interpreter.output import files
from mis.interpreter.output.oem import center_name, epoch_text

_LOWER = [("cx_x", 0, 0), ("cy_x", 1, 0), ("cy_y", 1, 1), ("cz_x", 2, 0), ("cz_y", 2, 1), ("cz_z", 2, 2),
          ("cx_dot_x", 3, 0), ("cx_dot_y", 3, 1), ("cx_dot_z", 3, 2), ("cx_dot_x_dot", 3, 3),
          ("cy_dot_x", 4, 0), ("cy_dot_y", 4, 1), ("cy_dot_z", 4, 2), ("cy_dot_x_dot", 4, 3), ("cy_dot_y_dot", 4, 4),
          ("cz_dot_x", 5, 0), ("cz_dot_y", 5, 1), ("cz_dot_z", 5, 2), ("cz_dot_x_dot", 5, 3),
          ("cz_dot_y_dot", 5, 4), ("cz_dot_z_dot", 5, 5)]


def opm_message(od: dict[str, Any], vehicle: str, scenario: str = "", time_system: str = "UTC",
                creation_date: str | None = None) -> ccsds_ndm.Opm:
    """The OPM of an `od` block (docs/output.md): its estimate and total covariance."""
    et = float(od["epoch_et"])
    x = [float(v) for v in od["estimate"]["values"][:6]]
    p = np.asarray(od["covariance"]["total"], dtype=float)[:6, :6]
    comment = (f"mis {__version__}: orbit determination of scenario \"{scenario}\" from "
               f"{', '.join(od['files'])}").encode("ascii", "replace").decode("ascii")
    header = ccsds_ndm.OdmHeader(creation_date=creation_date or datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S"),
                                 originator="MIS", comment=[comment])
    meta = ccsds_ndm.OpmMetadata(vehicle, vehicle, center_name=center_name(od["center"]), ref_frame="ICRF",
                                 time_system=time_system)
    data = ccsds_ndm.OpmData(ccsds_ndm.StateVector(epoch_text(et, time_system), *x))
    data.covariance_matrix = ccsds_ndm.OpmCovarianceMatrix(
        **{name: float(p[i, j]) for name, i, j in _LOWER}, cov_ref_frame="ICRF",
        comments=["total covariance of the estimate (noise + consider share), km, km/s"])
    return ccsds_ndm.Opm(header, ccsds_ndm.OpmSegment(meta, data))


def write(od: dict[str, Any], path: Path, vehicle: str, **kw: Any) -> Path:
    files.write_text(path, opm_message(od, vehicle, **kw).to_str("kvn"), encoding="ascii")
    return path
