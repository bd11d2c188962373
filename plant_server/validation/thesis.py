"""The thesis validation's numbers (`build`): our steady-state statistics against the
thesis's Table 3.2 speed by speed, for the representative and a calibrated parameter set, the
predictions on Tables 3.1, 3.3 and 3.4, the variance per band with and without each damping
element and on the FE catenary, the eigenmodes and the EN 50367 mean-force check. `plant-server validate` (plant_server/commands/validate.py) writes them as
docs/validation.md (its text: plant_server/validation/doc.py).

Every run is a thesis scenario (scenarios/thesis/*.toml) with --set overrides, stepped
in-process with the passive controller's zero control: the rows, and so the statistics,
that `plant-server run` of the same scenario records.
"""
from __future__ import annotations

import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from plant_server.data import CALIBRATED_2MASS_FILE, THESIS_TABLES_FILE

from plant_server.models.aero import thesis_table
from plant_server.models.catenary import catenary_from_name
from plant_server.models.pantograph.modal import modal_target
from plant_server.models.pantograph.params import load_params
from plant_server.config.scenario import load_scenario
from plant_server.calibration.checks import eigenmodes, mode_check
from plant_server.calibration.settings import CATENARY_PREFIX, is_catenary
from plant_server.calibration.stat_table import load_table
from plant_server.calibration.steady import simulate_many

__all__ = ["en50367_target", "scenario_case", "build", "rel", "ROOT", "DEFAULT_PARAMS", "DEFAULT_OUT", "CASES",
           "SCEN"]

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_PARAMS = CALIBRATED_2MASS_FILE
DEFAULT_OUT = ROOT / "docs" / "validation.md"
TABLE = f"{THESIS_TABLES_FILE}#table_3_2"
SCEN = ROOT / "scenarios" / "thesis"
CASES = {  # thesis table -> scenario (catenary, knee, preload)
    "3.1": "syt7-closed-50N", "3.2": "syt7-open-50N", "3.3": "syt15-closed-60N", "3.4": "syt15-open-60N"}
BAND_SPEEDS = (175.0, 250.0, 300.0)  # the spectrum without one damping element at a time
DAMPING_VARIANTS = {  # name -> --set that removes one damping element from the calibrated set
    "nocat": ["plant.catenary_params.damping=0.0"], "noc2": ["plant.overrides.c2=0.0"],
    "noc1": ["plant.overrides.c1=0.0"], "nocontact": ["plant.overrides.contact_damping=0.0"]}


def en50367_target(v_kmh: float) -> float:
    """EN 50367 target mean contact force (AC) [N], as in data/en50318.toml [en50367] (whose
    numbers are recorded there as a comment): 0.00047 v^2 + 90 up to 200 km/h, 0.00097 v^2 + 70 above."""
    return 0.00047 * v_kmh ** 2 + 90.0 if v_kmh <= 200.0 else 0.00097 * v_kmh ** 2 + 70.0


def rel(path: Path) -> str:
    path = Path(path).resolve()
    try:
        return path.relative_to(ROOT).as_posix()
    except ValueError:
        return path.as_posix()


def scenario_case(name: str, sets: list[str]) -> dict:
    """steady_stats kwargs for a thesis scenario with --set overrides (its exact n_steps)."""
    sc = load_scenario(SCEN / f"{name}.toml", sets)
    p = sc.plant
    return dict(model=p.model, catenary=p.catenary, catenary_params=p.catenary_params or None,
                direction=p.direction, preload=p.preload, speed_kmh=p.speed, actuator=p.actuator,
                overrides=p.overrides or None, dt=sc.run.dt, substeps=sc.run.substeps, t0=sc.run.t0,
                x0=sc.run.x0, n_steps=sc.n_steps, spans=None, skip_spans=sc.analysis.skip_spans,
                filter_hz=sc.analysis.filter_hz)


def fitted_values(path: Path) -> tuple[dict, dict]:
    """(fitted values by flat name, catenary rules as catenary.NAME; [calibration] table) of a
    parameter file; without [calibration]: the values that differ from thesis-2mass."""
    with open(path, "rb") as fh:
        info = tomllib.load(fh).get("calibration", {})
    p = load_params(str(path))
    values = {**dict(p.values), **{CATENARY_PREFIX + k: v for k, v in p.catenary_rules}}
    names = info.get("fitted") or [k for k, v in load_params("thesis-2mass").values if values.get(k) != v]
    return {k: values[k] for k in names}, info


def _modes(model: str, catenary: str, preload: float, direction: str, speeds) -> dict:
    """Eigenmodes of a set on a catenary, checked against that catenary's span-passing band."""
    from plant_server.plants.lumped import make_plant

    plant = make_plant(model=model, catenary=catenary, direction=direction, preload=preload,
                       speed_kmh=speeds[0], actuator="none")
    lo, hi = speeds[0] / 3.6 / plant.catenary.span, speeds[-1] / 3.6 / plant.catenary.span
    return {"band": (lo, hi), "modes": mode_check(eigenmodes(plant.chain), lo, hi),
            "damping": plant.catenary.damping, "presag": plant.catenary.describe()["presag_max"]}


def _low_mode(case: dict) -> tuple[float, float]:
    """(f [Hz], zeta) of the pantograph-catenary mode of a scenario case's linear model."""
    from plant_server.models.pantograph.linearize import state_matrix
    from plant_server.models.pantograph.modal import lowest_mode
    from plant_server.plants.lumped import make_plant

    keep = ("model", "catenary", "catenary_params", "direction", "preload", "speed_kmh", "actuator", "overrides")
    plant = make_plant(**{k: case[k] for k in keep})
    return lowest_mode(state_matrix(plant.chain)[0])


def build(params_path: Path, workers: int = 2) -> dict:
    """Run every series; returns the data the document is made of."""
    table = load_table(TABLE)
    speeds = list(table.speed)
    fitted, info = fitted_values(params_path)
    model = 'plant.model="' + Path(params_path).resolve().as_posix().replace('"', '\\"') + '"'
    ov = [f"plant.catenary_params.{k[len(CATENARY_PREFIX):]}={v!r}" if is_catenary(k)
          else f"plant.overrides.{k}={v!r}" for k, v in fitted.items()]
    series = {  # key -> (scenario, sets)
        "rep": ("syt7-open-50N", []), "cal": ("syt7-open-50N", [model]),
        "cal3": ("syt7-open-50N", ["plant.model=thesis-3mass", *ov]),
        "rep3": ("syt7-open-50N", ["plant.model=thesis-3mass"]),
        "cal_nosag": ("syt7-open-50N", [model, "plant.catenary_params.presag=0.0"]),
        "rep_nosag": ("syt7-open-50N", ["plant.catenary_params.presag=0.0"]),
        # what made the std flat before issue 13: head units at the stagger, no catenary damper
        "rep_b03": ("syt7-open-50N", ["plant.overrides.b=0.3"]),
        "rep_nodamp": ("syt7-open-50N", ["plant.catenary_params.damping=0.0"]),
        "rep_b03_nodamp": ("syt7-open-50N", ["plant.overrides.b=0.3", "plant.catenary_params.damping=0.0"]),
    }
    for tab, scen in CASES.items():
        if tab != "3.2":
            series[f"cal_{tab}"] = (scen, [model])
            series[f"rep_{tab}"] = (scen, [])
    # the spectrum with and without each damping element (doc_spectrum.py), at fewer speeds
    variant_speeds = [v for v in speeds if v in BAND_SPEEDS]
    for tab, scen in CASES.items():
        for var, sets in DAMPING_VARIANTS.items():
            series[f"cal_{tab}_{var}"] = (scen, [model, *sets])
        # the same pantograph on the FE catenary (the waves the lumped dashpot stands in for)
        series[f"fe_{tab}"] = (scen, [model, f'plant.catenary="fe:{scenario_case(scen, [])["catenary"]}"'])
    cases, keys = [], []
    for key, (scen, sets) in series.items():
        for v in (variant_speeds if key.split("_")[-1] in DAMPING_VARIANTS else speeds):
            cases.append({**scenario_case(scen, [*sets, f"plant.speed={v!r}"]), "bands": True})
            keys.append(key)
    pool = ProcessPoolExecutor(workers) if workers > 1 else None
    try:
        flat = simulate_many(cases, pool)
    finally:
        if pool is not None:
            pool.shutdown()
    res: dict[str, list[dict]] = {k: [] for k in series}
    for k, st in zip(keys, flat):
        res[k].append(st)
    cats = {}
    for name in ("SYT 7.0/9.8", "SYT 15/15"):
        c = catenary_from_name(name)
        d = c.describe()
        cats[name] = {"span": c.span, "k_mean": c.k_mean, "k_min": d["k_min"], "k_max": d["k_max"],
                      "presag": d["presag_max"], "presag_design_force": d["presag_design_force"],
                      "damping": d["damping"], "wave_speed": c.wave_speed}
    case_info, modes = {}, {}
    for tab, scen in CASES.items():
        c = scenario_case(scen, [])
        case_info[tab] = {"scenario": scen, "catenary": c["catenary"], "direction": c["direction"],
                          "preload": c["preload"], "aero": dict(zip(*thesis_table(c["direction"])))}
        if tab in ("3.2", "3.3"):  # one case per catenary
            for key, m in (("rep", "thesis-2mass"), ("cal", str(params_path))):
                modes[(key, c["catenary"])] = _modes(m, c["catenary"], c["preload"], c["direction"], speeds)
    damping_modes = {}
    for tab, scen in CASES.items():
        for var, sets in {"all": [], **DAMPING_VARIANTS}.items():
            damping_modes[(tab, var)] = _low_mode(scenario_case(scen, [model, *sets]))
    return {"table": table, "speeds": speeds, "res": res, "damping_modes": damping_modes,
            "variant_speeds": variant_speeds, "series": series, "fitted": fitted, "info": info,
            "params_rel": rel(params_path), "table_rel": f"{rel(Path(TABLE.partition('#')[0]))}#table_3_2",
            "rep": dict(load_params("thesis-2mass").values), "cases": case_info, "modes": modes,
            "cal_values": dict(load_params(str(params_path)).values),
            "cal_rules": dict(load_params(str(params_path)).catenary_rules), "catenaries": cats,
            "mode_hz": modal_target(scenario_case(series["rep3"][0], [])["catenary"])[0],  # its catenary's lowest mode
            "en50367": [en50367_target(v) for v in speeds]}
