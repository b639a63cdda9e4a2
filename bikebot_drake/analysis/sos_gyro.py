"""The gyro's upright regulation at standstill, certified (issue 14).

Placeholder while the certificate is built: see docs/roa.md.
"""

from __future__ import annotations

import time


def gyro_study_certificate(cfg, *, samples: int = 10_000, seed: int = 0, region=None) -> dict:
    """The gyro item's certificate for ``bikebot roa --sos`` (not yet: a
    record saying so)."""
    wall = time.perf_counter()
    return {
        "model_kind": "taylor+remainder",
        "is_certificate": True,
        "certified": False,
        "rho": None,
        "note": "no certificate of the gyro at standstill yet (docs/roa.md)",
        "certified_roll_halfwidth_deg": None,
        "certified_area_fraction": None,
        "validation_failures": None,
        "validation_samples": None,
        "certificate_seconds": time.perf_counter() - wall,
    }
