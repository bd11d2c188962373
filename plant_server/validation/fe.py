"""Writes docs/fe-validation.md and its figures from fresh runs of the FE catenary plant.

    python -m plant_server.validation.fe [--out docs/fe-validation.md] [--quick]

Everything in the document is computed here (nothing typed in by hand but the prose):
the EN 50318 table at 250 and 300 km/h, the mesh / time-step convergence, the wave
speed, the static stiffness against models/fe/static.py, the thesis's chapter-8 comparison (std of
the contact force against speed, lumped 2-mass and 3-mass against FE, on the 60 m SYT 7.0/9.8,
with the catenaries' lowest modes), cost.
--quick: fewer speeds in the chapter-8 sweep and no convergence study (for a look);
--data FILE keeps the computed numbers, --render-only rewrites the text from them;
--only ch8 runs the chapter-8 sweep alone and replaces that section (and its figure) in --out.
Takes ~10 minutes on 2 cores (--only ch8: ~5).
"""

from __future__ import annotations

import argparse
import math
import pickle
import time
from pathlib import Path

import numpy as np

from plant_server.models.fe import static as fe_static
from plant_server.models.fe.model import fe_model, clear_memory_cache
from plant_server.analysis.en50318 import en50318_ranges
from plant_server.models.fe import modes
from plant_server.models.fe.params import fe_catenary_params
from plant_server.plants.lumped import make_plant
from plant_server.validation.fe_fast import fast_rows
from plant_server.validation.runs import en50318_case, fe_std, lumped_std
from plant_server.validation.wave import pulse_speed, pulse_speed_in_model
from plant_server.validation.fe_doc import CH8_HEADING, PRESAG_BEFORE, render, render_ch8
from plant_server.models.pantograph.params import load_params

ROOT = Path(__file__).resolve().parents[2]
# The thesis's chapter 8 compares its lumped models with an FE program on a 60 m span (where
# its 0.80 Hz comes from): of our catenaries, SYT 7.0/9.8 is the thesis's own 60 m one, run with
# the thesis pantograph as in Table 3.2 (EN 50318's 60 m line belongs to another pantograph).
CH8_CATENARY = "SYT 7.0/9.8"
CH8_SPEEDS = (100.0, 140.0, 180.0, 210.0, 240.0, 270.0, 300.0)  # up to 0.8 of its wave speed
CH8_SPANS, CH8_SKIP = 10, 3
MODAL_CATENARIES = ("SYT 7.0/9.8", "SYT 15/15", "en50318")
PARTING_REL = 0.20  # a lumped model "parts" from the FE one where their std differ by more than this

__all__ = ["main", "collect"]


def static_rows() -> list[dict]:
    rows = []
    fe = fe_catenary_params("en50318")
    en_static = {"span": fe["span"], "dropper_positions": fe["dropper_positions"],
                 "messenger_tension": fe["messenger_tension"], "contact_tension": fe["contact_tension"],
                 "contact_mass": fe["contact_mass"], "stitch_length": 0.0, "stitch_tension": 0.0,
                 "zigzag": fe["zigzag"], "presag": fe["presag_m"],
                 "dropper_stiffness": fe["dropper_stiffness"], "steady_arm_stiffness": fe["steady_arm_stiffness"],
                 "messenger_support_stiffness": fe["messenger_support_stiffness"]}
    for name in ("en50318", "SYT 15/15", "SYT 7.0/9.8"):
        ref = fe_static.static_catenary(en_static if name == "en50318" else name, spans=5, points=261)
        h = fe_catenary_params(name)["element_size"]
        for label, extra in (("tension only (EI = 0)", {"contact_EI": 0.0, "messenger_EI": 0.0}),
                             (f"tension only, elements {h / 2:g} m", {"contact_EI": 0.0, "messenger_EI": 0.0,
                                                                    "element_size": h / 2}),
                             ("with bending EI", {})):
            m = fe_model(fe_catenary_params(name, {"spans": 5, **extra}))
            k = np.interp(ref.x, m.k_x, m.k_tab)
            rows.append({"name": name, "case": label, "k_mean_static": ref.k_mean, "k_mean_fe": m.k_mean,
                         "mean_dev": m.k_mean / ref.k_mean - 1.0, "max_dev": float(np.max(np.abs(k / ref.k - 1.0))),
                         "k_min": float(m.k_tab.min()), "k_max": float(m.k_tab.max())})
    return rows


def wave_rows() -> list[dict]:
    rows = []
    for name in ("en50318", "SYT 15/15", "SYT 7.0/9.8"):
        p = fe_catenary_params(name)
        r = pulse_speed(p["contact_tension"], p["contact_mass"], p["contact_EI"], element_size=p["element_size"])
        free = fe_model(fe_catenary_params(name, {"spans": 3, "dropper_stiffness": 1e-3, "steady_arm_stiffness": 0.0}))
        r["in_model"] = pulse_speed_in_model(free, 1.5 * free.mesh.span)["c_fe"]
        rows.append({"name": name, **r})
    return rows


def modal_rows() -> list[dict]:
    """The first band of each FE catenary (models/fe/modes.py) and the span-string rule."""
    rows = []
    for name in MODAL_CATENARIES:
        p = fe_catenary_params(name)
        f = modes.band(name)
        rows.append({"name": name, "span": p["span"], "spans": p["spans"], "lowest": float(f[0]),
                     "top": float(f[-1]), "rule": modes.string_rule_hz(p)})
    return rows


def ch8(speeds) -> dict:
    p = fe_catenary_params(CH8_CATENARY)
    c = math.sqrt(p["contact_tension"] / p["contact_mass"]) * 3.6  # km/h, the contact wire's wave speed
    rows = []
    for v in speeds:
        t0 = time.perf_counter()
        fe = fe_std("thesis-2mass", "fe:" + CH8_CATENARY, v, CH8_SPANS, CH8_SKIP)
        rows.append({"speed": v, "frac": v / c, "fe": fe["std"], "fe_mean": fe["mean"], "fe_loss": fe["loss_pct"],
                     "l2": lumped_std("thesis-2mass", CH8_CATENARY, v, CH8_SPANS, CH8_SKIP),
                     "l3": lumped_std("thesis-3mass", CH8_CATENARY, v, CH8_SPANS, CH8_SKIP),
                     "wall_s": time.perf_counter() - t0})
        print(f"  ch.8 {v:g} km/h: FE {fe['std']:.1f} N, 2-mass {rows[-1]['l2']:.1f} N, "
              f"3-mass {rows[-1]['l3']:.1f} N", flush=True)
    three = make_plant(model="thesis-3mass", catenary=CH8_CATENARY, speed_kmh=speeds[0]).describe()
    return {"c_kmh": c, "rows": rows, "parting": {k: parting(rows, k) for k in ("l2", "l3")},
            "catenary": CH8_CATENARY, "span": p["span"], "tension": p["contact_tension"], "rho": p["contact_mass"],
            "preload": three["preload"], "modal": three["modal_catenary"], "modes": modal_rows(),
            "parting_rel": PARTING_REL}


def parting(rows: list[dict], key: str) -> dict:
    """The speed from which on |std_lumped / std_FE - 1| stays above PARTING_REL (linear
    interpolation between the sampled speeds); None if it never does."""
    dev = [abs(r[key] / r["fe"] - 1.0) for r in rows]
    idx = None
    for i in range(len(rows) - 1, -1, -1):
        if dev[i] > PARTING_REL:
            idx = i
        else:
            break
    if idx is None:
        return {"speed": None, "frac": None, "dev": dev}
    if idx == 0:
        v = rows[0]["speed"]
    else:
        a, b = rows[idx - 1], rows[idx]
        da, db = dev[idx - 1], dev[idx]
        v = a["speed"] + (PARTING_REL - da) / (db - da) * (b["speed"] - a["speed"])
    return {"speed": v, "frac": v / (rows[0]["speed"] / rows[0]["frac"]), "dev": dev}


def convergence() -> list[dict]:
    rows = []
    h = fe_catenary_params("en50318")["element_size"]
    for label, cp, sub in ((f"element {2 * h:.2f} m, 1 ms", {"element_size": 2 * h}, 1),
                           (f"element {h:.2f} m, 1 ms (default)", {}, 1),
                           (f"element {h / 2:.2f} m, 1 ms", {"element_size": h / 2}, 1),
                           (f"element {h / 4:.3f} m, 1 ms", {"element_size": h / 4}, 1),
                           (f"element {h:.2f} m, 0.5 ms (substeps 2)", {}, 2)):
        r = en50318_case(300.0, cp, substeps=sub)
        rows.append({"case": label, **{k: r[k] for k in ("mean", "std", "max", "min", "uplift_at_support_mm",
                                                          "wall_s")}})
        print(f"  convergence {label}: std {r['std']:.2f} N", flush=True)
    return rows


def sensitivity() -> list[dict]:
    """Not used for the table: how much the result moves with the modelling options and
    with the inputs the data marks as secondary."""
    rows = []
    zeta = fe_catenary_params("en50318")["damping_ratio"]
    lift = 0.5 * (1.0 + 20.0) / math.sqrt(20.0)  # raises the Rayleigh curve's minimum (4.5 Hz) to zeta
    for speed, label, cp in ((300.0, "droppers linear (no slack)", {"slack_droppers": 0}),
                             (300.0, f"damping ratio >= {zeta:g} over 1-20 Hz (Rayleigh x {lift:.2f})",
                              {"damping_ratio": zeta * lift}),
                             (300.0, PRESAG_BEFORE, {"presag": 0.055}),
                             (250.0, PRESAG_BEFORE, {"presag": 0.055})):
        rows.append(sensitivity_row(speed, label, cp))
    return rows


def sensitivity_row(speed: float, label: str, cp: dict) -> dict:
    r = en50318_case(speed, cp)
    return {"speed": speed, "case": label, **{k: r[k] for k in ("mean", "std", "max", "min", "stat_max", "stat_min",
                                                                "loss_pct", "uplift_at_support_mm")}}


def windows(case: dict) -> list[dict]:
    """The statistics of the same 20 Hz-filtered run over other central windows."""
    from plant_server.analysis.contact import lowpass

    tr = case["trace"]
    f = lowpass(tr["t"], tr["force"], 20.0)
    out = []
    for label, a, b in (("spans 5-6 (x = 240-360 m, the table)", 240.0, 360.0),
                        ("span 5 (x = 240-300 m)", 240.0, 300.0), ("span 6 (x = 300-360 m)", 300.0, 360.0),
                        ("spans 4-7 (x = 180-420 m)", 180.0, 420.0)):
        m = (tr["x"] >= a - 1e-9) & (tr["x"] <= b + 1e-9)
        fw = f[m]
        out.append({"window": label, "mean": float(fw.mean()), "std": float(fw.std()),
                    "max": float(fw.max()), "min": float(fw.min())})
    return out


def figures(cases: dict, ch8_data: dict | None, img: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from plant_server.analysis.contact import lowpass

    img.mkdir(parents=True, exist_ok=True)
    names = {}
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for v, c in cases.items():
        tr = c["trace"]
        axes[0].plot(tr["x"], lowpass(tr["t"], tr["force"], 20.0), lw=1.0, label=f"{v:g} km/h")
        axes[1].plot(tr["x"], tr["support_uplift"][:, 4:7] * 1e3, lw=0.8)
    for ax in axes:
        ax.axvspan(240, 360, color="0.9", zorder=0)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("contact force, 20 Hz [N]")
    axes[0].legend()
    axes[1].set_ylabel("CW uplift at x = 240, 300, 360 m [mm]")
    axes[1].set_xlabel("x [m] (grey: evaluation window, spans 5-6)")
    axes[0].set_xlim(150, 450)
    fig.tight_layout()
    names["en50318"] = "img/fe_en50318_force.png"
    fig.savefig(img / "fe_en50318_force.png", dpi=110)
    plt.close(fig)
    if ch8_data:
        names["ch8"] = ch8_figure(ch8_data, img)
    return names


def ch8_figure(ch8_data: dict, img: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img.mkdir(parents=True, exist_ok=True)
    rows = ch8_data["rows"]
    v = [r["speed"] for r in rows]
    fig, ax = plt.subplots(figsize=(8, 4.8))
    ax.plot(v, [r["fe"] for r in rows], "o-", label="FE catenary (waves)")
    ax.plot(v, [r["l2"] for r in rows], "s--", label="lumped 2-mass (k(x) spring)")
    ax.plot(v, [r["l3"] for r in rows], "^--",
            label=f"lumped 3-mass (modal mass, {ch8_data['modal']['target_hz']:.2f} Hz)")
    for key, style in (("l2", ":"), ("l3", "-.")):
        p = ch8_data["parting"][key]
        if p["speed"]:
            ax.axvline(p["speed"], color="0.5", ls=style, lw=1)
    c = ch8_data["c_kmh"]
    top = ax.secondary_xaxis("top", functions=(lambda s: s / c, lambda f: f * c))
    top.set_xlabel("speed / wave speed of the contact wire")
    ax.set_xlabel("speed [km/h]")
    ax.set_ylabel("std of the contact force, 20 Hz [N]")
    ax.set_title(f"thesis-2mass on {ch8_data['catenary']} (thesis ch. 8)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(img / "fe_ch8_std_vs_speed.png", dpi=110)
    plt.close(fig)
    return "img/fe_ch8_std_vs_speed.png"


def replace_ch8(doc: str, section: str) -> str:
    """`doc` with its chapter-8 section (from its heading to the next '## ') replaced."""
    start = doc.find(CH8_HEADING)
    if start < 0:
        raise ValueError(f"no {CH8_HEADING!r} section to replace; run without --only")
    end = doc.find("\n## ", start + len(CH8_HEADING))
    return doc[:start] + section + (doc[end + 1:] if end >= 0 else "")


def collect(quick: bool = False) -> dict:
    t0 = time.perf_counter()
    data: dict = {"ranges": en50318_ranges()}
    print("EN 50318 cases ...", flush=True)
    clear_memory_cache()  # so that the 300 km/h case's build time is a real one (the Cost section)
    data["cases"] = {v: en50318_case(v, keep_trace=True) for v in (300.0, 250.0)}
    data["windows"] = {v: windows(c) for v, c in data["cases"].items()}
    print("static stiffness, wave speed ...", flush=True)
    data["static"] = static_rows()
    data["wave"] = wave_rows()
    data["convergence"] = [] if quick else convergence()
    print("the fast plant against the direct integration ...", flush=True)
    data["fast"] = fast_rows(data["cases"])
    data["sensitivity"] = [] if quick else sensitivity()
    print("chapter 8 sweep ...", flush=True)
    data["ch8"] = ch8(CH8_SPEEDS[::2] if quick else CH8_SPEEDS)
    data["params"] = fe_catenary_params("en50318")
    data["params_syt"] = fe_catenary_params("SYT 15/15")
    data["model"] = fe_model(data["params"])
    data["kc"] = load_params("en50318-2mass").contact_stiffness
    data["elapsed_s"] = time.perf_counter() - t0
    return data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "docs" / "fe-validation.md"))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--data", help="pickle file: save the computed data there, or with --render-only read it")
    ap.add_argument("--render-only", action="store_true", help="re-render from --data without running")
    ap.add_argument("--only", choices=("ch8",), help="run one section and replace it in --out")
    a = ap.parse_args(argv)
    out = Path(a.out)
    if a.only == "ch8":
        t0 = time.perf_counter()
        data = {"ch8": ch8(CH8_SPEEDS[::2] if a.quick else CH8_SPEEDS)}
        data["figures"] = {"ch8": ch8_figure(data["ch8"], out.parent / "img")}
        out.write_text(replace_ch8(out.read_text(), render_ch8(data)))
        print(f"wrote the chapter-8 section of {out} ({time.perf_counter() - t0:.0f} s)")
        return 0
    if a.render_only:
        if not a.data:
            ap.error("--render-only needs --data FILE")
        with open(a.data, "rb") as fh:
            data = pickle.load(fh)
    else:
        data = collect(a.quick)
        if a.data:
            with open(a.data, "wb") as fh:
                pickle.dump(data, fh)
    data["figures"] = figures(data["cases"], data["ch8"], out.parent / "img")
    out.write_text(render(data))
    print(f"wrote {out} ({data['elapsed_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
