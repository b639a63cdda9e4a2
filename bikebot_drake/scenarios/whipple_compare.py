"""The same laws on the kinematic plant and on the Whipple bicycle, side by
side (issue 17): the paper's scenarios, a servo-bandwidth sweep and a speed
sweep, each a pair of runs of one config (``SimulationConfig`` and the
:class:`~bikebot_drake.whipple_simulation.WhippleConfig` with the same
fields), run on the sweep engine (:mod:`bikebot_drake.sweeps.engine`), every
run kept as its metrics in the result store
(:class:`~bikebot_drake.sweeps.store.ResultStore`, keyed by the item's full
config), so a stopped comparison resumes and a changed setting recomputes.

    table = compare_whipple(out_dir="out/whipple/compare")
    table["rows"][0]["kinematic"]["position_error_mean_m"]
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from bikebot_drake import config as config_io
from bikebot_drake._io import write_atomic
from bikebot_drake.simulation import SimulationConfig
from bikebot_drake.whipple_simulation import ServoConfig, WhippleConfig

#: Metrics the table keeps of each run.
KEPT = (
    "end_cause",
    "fell",
    "completed",
    "sim_time_s",
    "position_error_mean_m",
    "position_error_max_m",
    "roll_error_max_deg",
    "steer_max_deg",
    "orbit_amplitude_deg",
    "pivot_max_deg",
    "steer_torque_max_Nm",
    "steer_torque_peak_Nm",
    "steer_torque_demand_peak_Nm",
    "steer_torque_saturated_fraction",
    "steer_servo_error_max_deg",
    "rear_torque_max_Nm",
    "front_contact_height_max_m",
    "wall_time_s",
)


#: rad/s: the flywheel spin of the gyro scenarios, twice Table 1's momentum
#: (3000 rpm): Table 1's own cannot hold the 2 deg orbit from the -1.2 deg
#: release and falls at 1.54 s on both plants (docs/gyro.md, Fig. 10).
GYRO_OMEGA_S = 314.16


def paper_items(duration: float = 15.0, transient: float = 5.0) -> list[dict]:
    """The paper's scenarios (Sec. 4.2): line and circle (R = 6 m, 2.1 m/s,
    C) for ``duration`` s; the "8" (R = 6 m, 2.1 m/s) under C and C-bar for
    40 s, both lobes (transient 10 s); stationary (released at -1.2 deg,
    20 s) and switching (cruise 2 m/s, C-bar, its own 57 s profile) at
    :data:`GYRO_OMEGA_S`."""
    base = {"duration": duration, "transient": transient, "radius": 6.0, "speed": 2.1}
    eight = {**base, "scenario": "figure8", "duration": 40.0, "transient": 10.0}
    gyro = {"params": {"omega_s": GYRO_OMEGA_S}, "transient": transient}
    return [
        {"group": "paper", "label": "line C", "config": {**base, "scenario": "line"}},
        {"group": "paper", "label": "circle C", "config": {**base, "scenario": "circle"}},
        {"group": "paper", "label": "figure8 C", "config": {**eight, "controller": "C"}},
        {"group": "paper", "label": "figure8 Cbar", "config": {**eight, "controller": "Cbar"}},
        {
            "group": "paper",
            "label": "stationary",
            "config": {**gyro, "scenario": "stationary", "duration": 20.0},
        },
        {
            "group": "paper",
            "label": "switching Cbar",
            "config": {**gyro, "scenario": "switching", "speed": 2.0, "controller": "Cbar"},
        },
    ]


def bandwidth_items(
    bandwidths=(2.0, 3.0, 5.0, 10.0, 20.0, 80.0), duration: float = 15.0, transient: float = 5.0
) -> list[dict]:
    """The circle (R = 6 m, 2.1 m/s, C) on the Whipple bicycle with
    steer-servo bandwidths ``bandwidths`` (rad/s); the default 40 rad/s is
    the paper item "circle C"."""
    cfg = {"duration": duration, "transient": transient, "radius": 6.0, "speed": 2.1, "scenario": "circle"}
    return [
        {
            "group": "bandwidth",
            "label": f"circle C, servo {b:g} rad/s",
            "config": cfg,
            "servo": {"bandwidth": b},
            "kinematic": False,
        }
        for b in bandwidths
    ]


def speed_items(speeds=(1.0, 3.5, 5.0), duration: float = 15.0, transient: float = 5.0) -> list[dict]:
    """The circle (R = 6 m, C) at ``speeds`` (m/s); 2.1 m/s is the paper item."""
    return [
        {
            "group": "speed",
            "label": f"circle C {v:g} m/s",
            "config": {
                "duration": duration,
                "transient": transient,
                "radius": 6.0,
                "speed": v,
                "scenario": "circle",
            },
        }
        for v in speeds
    ]


def _key(item) -> str:
    return item["group"] + "__" + item["label"].replace(" ", "_").replace("/", "")


def _run_item(item: dict) -> dict:
    from bikebot_drake.loop.run import run

    row = {"group": item["group"], "label": item["label"], "config": item["config"]}
    if item.get("kinematic", True):
        row["kinematic"] = _kept(run(config=config_io.from_data(SimulationConfig, item["config"])).metrics)
    servo = ServoConfig(**item.get("servo", {}))
    whipple = config_io.from_data(WhippleConfig, item["config"]).replace(servo=servo)
    row["whipple"] = _kept(run(config=whipple).metrics)
    row["servo"] = dataclasses.asdict(servo)
    return row


def _kept(metrics: dict) -> dict:
    return {k: metrics.get(k) for k in KEPT}


def _check_row(row) -> None:
    if not (isinstance(row, dict) and isinstance(row["whipple"], dict) and isinstance(row["label"], str)):
        raise TypeError("a row needs a label and the Whipple run's metrics")


def compare_whipple(
    *,
    out_dir,
    items: list[dict] | None = None,
    workers: int = 2,
    scheduler: str | None = None,
    fresh: bool = False,
    progress: bool = False,
    announce=print,
) -> dict:
    """Run ``items`` (default: :func:`paper_items`, :func:`bandwidth_items`,
    :func:`speed_items`) on both plants on the sweep engine (a local Dask
    cluster of ``workers`` processes, the cluster at ``scheduler``, or
    "in-process"); keep each row in the result store ``out_dir/rows/``
    (``<key>-<hash of the item>.json``: reused only when the stored item
    equals the requested one; ``fresh``: recompute all) and write the table
    to ``out_dir/whipple_compare.json``.

    Returns:
        {"rows": [...]}, each row {"group", "label", "config", "servo",
        "kinematic" (absent in the bandwidth sweep), "whipple"}: the KEPT metrics.
    """
    from bikebot_drake.sweeps.engine import run_tasks
    from bikebot_drake.sweeps.store import ResultStore

    items = paper_items() + bandwidth_items() + speed_items() if items is None else items
    store = ResultStore(Path(out_dir) / "rows", fresh=fresh)
    keys = [store.key(_key(it), it) for it in items]
    if len(set(keys)) != len(keys):
        raise ValueError("compare_whipple: two items have the same config")
    by_key = dict(zip(keys, items, strict=True))
    rows = {}
    for key, it in by_key.items():
        rec = store.get(key, it, check=_check_row)
        if rec is not None:
            rows[key] = rec["result"]

    def keep(key, row):
        rows[key] = store.put(key, by_key[key], row)["result"]

    todo = [(k, it) for k, it in by_key.items() if k not in rows]
    run_tasks(_task, todo, on_result=keep, workers=workers, scheduler=scheduler, total=len(items),
              desc="whipple compare", unit="item", progress=progress, announce=announce)  # fmt: skip
    table = {"rows": [rows[k] for k in keys]}
    write_atomic(Path(out_dir) / "whipple_compare.json", json.dumps(table, indent=2) + "\n")
    return table


def _task(item: dict) -> dict:
    """The engine's task: :func:`_run_item`, looked up when it runs."""
    return _run_item(item)
