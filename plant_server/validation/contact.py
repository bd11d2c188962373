"""Does the penalty contact spring decide the result? Passive std of the contact force against
the contact stiffness, for the lumped models on the SYT catenaries (issue 22, item 1).

    python -m plant_server.validation.contact                  # the whole grid (~10 min on 2 cores)
    python -m plant_server.validation.contact --speeds 250 --models thesis-3mass
    python -m plant_server.validation.contact --fe --speeds 250 --catenaries "SYT 15/15"   # the FE plant

Each row: the std (20 Hz low-pass, EN 50317 window: 2 spans skipped at each end, 8 evaluated)
at contact stiffness 25, 50 (the default) and 100 kN/m, and the largest deviation from the
default's std. --fe runs the finite-element plant (fe:<catenary>, thesis-2mass pantograph)
instead: the truth the lumped models are held to. The thesis's pairings: SYT 7.0/9.8 with 50 N preload, SYT 15/15 with 60 N,
closed knee, passive, dt 1 ms with 2 RK4 substeps. Exit status 1 when a deviation exceeds
--tolerance (10 %), 2 on bad arguments.
"""
from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor



__all__ = ["passive_std", "fe_passive_std", "sensitivity_rows", "CONTACT_STIFFNESSES", "DEFAULT_STIFFNESS", "main"]

CONTACT_STIFFNESSES = (25000.0, 50000.0, 100000.0)
DEFAULT_STIFFNESS = 50000.0
MODELS = ("thesis-2mass", "thesis-3mass")
CATENARIES = ("SYT 7.0/9.8", "SYT 15/15")
SPEEDS = (175.0, 200.0, 225.0, 250.0, 275.0, 300.0)


def passive_std(model: str, catenary: str, speed_kmh: float, contact_stiffness: float, *,
                spans: int = 8, skip: int = 2, substeps: int = 2, direction: str = "closed") -> float:
    """std [N] of the passive contact force over `spans` evaluated spans (skip + spans + skip run)."""
    from plant_server.plants.lumped import make_plant
    from plant_server.validation.runs import passive_force_std

    plant = make_plant(model=model, catenary=catenary, speed_kmh=speed_kmh, actuator="none",
                       direction=direction, substeps=substeps,
                       overrides={"contact_stiffness": float(contact_stiffness)})
    return passive_force_std(plant, speed_kmh, spans + 2 * skip, skip)


def fe_passive_std(model: str, catenary: str, speed_kmh: float, contact_stiffness: float, *,
                   spans: int = 8, skip: int = 2, direction: str = "closed") -> float:
    """passive_std on the finite-element plant fe:<catenary> (skip + spans + skip spans meshed)."""
    from plant_server.analysis.contact import contact_statistics as stats
    from plant_server.plants.fe import make_fe_plant
    from plant_server.validation.runs import run_passive

    plant = make_fe_plant(model=model, catenary=f"fe:{catenary}", catenary_params={"spans": spans + 2 * skip},
                          speed_kmh=speed_kmh, actuator="none", direction=direction,
                          overrides={"contact_stiffness": float(contact_stiffness)})
    span = plant.model.mesh.span
    r = run_passive(plant, span * (spans + 2 * skip))
    return float(stats(r["t"], r["x"], r["force"], span=span, skip_spans=skip)["std"])


def _one(args) -> float:
    fn = fe_passive_std if args[6] else passive_std
    return fn(*args[:4], spans=args[4], skip=args[5])


def sensitivity_rows(models=MODELS, catenaries=CATENARIES, speeds=SPEEDS, stiffnesses=CONTACT_STIFFNESSES,
                     *, spans: int = 8, skip: int = 2, workers: int = 1, fe: bool = False) -> list[dict]:
    """One row per (model, catenary, speed): std per stiffness and the largest relative
    deviation from the default stiffness's std."""
    if DEFAULT_STIFFNESS not in stiffnesses:
        stiffnesses = (*stiffnesses, DEFAULT_STIFFNESS)
    keys = [(m, c, v) for m in models for c in catenaries for v in speeds]
    jobs = [(m, c, v, k, spans, skip, fe) for (m, c, v) in keys for k in stiffnesses]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            stds = list(pool.map(_one, jobs))
    else:
        stds = [_one(j) for j in jobs]
    rows, it = [], iter(stds)
    for m, c, v in keys:
        by_k = {k: next(it) for k in stiffnesses}
        ref = by_k[DEFAULT_STIFFNESS]
        rows.append({"model": m, "catenary": c, "speed_kmh": v, "std": by_k,
                     "max_dev": max(abs(s - ref) / ref for s in by_k.values())})
    return rows


def _table(rows: list[dict], stiffnesses) -> str:
    head = " | ".join(f"std {k / 1000:g} kN/m" for k in stiffnesses)
    lines = [f"| model | catenary | speed km/h | {head} | largest deviation from 50 kN/m |",
             "|---|---|---:|" + "---:|" * len(stiffnesses) + "---:|"]
    for r in rows:
        cells = " | ".join(f"{r['std'][k]:.2f}" for k in stiffnesses)
        lines.append(f"| {r['model']} | {r['catenary']} | {r['speed_kmh']:g} | {cells} | {100 * r['max_dev']:.1f} % |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m plant_server.validation.contact", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="+", default=list(MODELS))
    ap.add_argument("--catenaries", nargs="+", default=list(CATENARIES))
    ap.add_argument("--speeds", nargs="+", type=float, default=list(SPEEDS), metavar="KMH")
    ap.add_argument("--stiffness", nargs="+", type=float, default=list(CONTACT_STIFFNESSES), metavar="N_PER_M")
    ap.add_argument("--spans", type=int, default=8, help="evaluated spans (8)")
    ap.add_argument("--tolerance", type=float, default=0.10, help="largest allowed deviation (0.10)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--fe", action="store_true", help="the finite-element plant (models: thesis-2mass only)")
    a = ap.parse_args(argv)
    if a.fe:
        a.models = [m for m in a.models if m != "thesis-3mass"]  # the FE plant brings its own catenary
    stiff = tuple(sorted({*a.stiffness, DEFAULT_STIFFNESS}))
    try:
        rows = sensitivity_rows(a.models, a.catenaries, a.speeds, stiff, spans=a.spans, workers=a.workers, fe=a.fe)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(_table(rows, stiff))
    worst = max(rows, key=lambda r: r["max_dev"])
    ok = worst["max_dev"] <= a.tolerance
    print(f"\nlargest deviation {100 * worst['max_dev']:.1f} % ({worst['model']}, {worst['catenary']}, "
          f"{worst['speed_kmh']:g} km/h): {'within' if ok else 'OUTSIDE'} +-{100 * a.tolerance:g} %")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
