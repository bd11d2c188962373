"""The spectrum section of docs/validation.md: where the variance of the contact force lies,
per band, on the thesis cases with the calibrated set, without each damping element, and with
the same set on the FE catenary, the wave model that is the truth for where the variance lies
(pure formatting of what validation.build returns; the bands: analysis/bands.py)."""
from __future__ import annotations

from plant_server.analysis.bands import BAND_NAMES
from plant_server.analysis.validity import LUMPED_WAVE_FRACTION

__all__ = ["spectrum_section"]

VARIANT_LABELS = {"all": "calibrated", "nocat": "no catenary damper", "noc2": "no frame damper c2",
                  "noc1": "no head damper c1", "nocontact": "no contact damper"}
FE_LABEL = "FE catenary, same set"


def _row(cells) -> str:
    return "| " + " | ".join(cells) + " |"


def _largest(bands: dict) -> str:
    return max(BAND_NAMES[:-1], key=lambda k: bands[k])


def spectrum_section(data: dict) -> list[str]:
    r, v, vs = data["res"], data["speeds"], data["variant_speeds"]
    L = ["## The spectrum: where the variance lies", "",
         "Share of the window's variance of the 20 Hz filtered force per band (`plant_server/analysis/"
         "bands.py`): the span-passing harmonics n v/L (±0.25 v/L each; span_4-5 together), the dropper "
         "band v/(mean dropper spacing) ± 0.5 v/L, and the rest up to 20 Hz. The thesis explains the rise "
         "of the std with speed by the first resonance of the pantograph–catenary system (3.1.2); the low "
         "mode's f_n and damping ratio ζ (linear model at the mean stiffness) are given with each variant. "
         "Every variant removes one damping element from the calibrated set and is not refitted.", ""]
    for tab, case in data["cases"].items():
        key = "cal" if tab == "3.2" else f"cal_{tab}"
        L += [f"**Table {tab}'s case** — {case['catenary']}, {case['direction']} knee, {case['preload']:g} N", ""]
        L += [_row(["variant", "speed km/h", "std N", *BAND_NAMES, "largest", "low mode f_n Hz / ζ"]),
              "|" + "---:|" * (len(BAND_NAMES) + 5)]
        for var, label in VARIANT_LABELS.items():
            stats = r[key] if var == "all" else r[f"cal_{tab}_{var}"]
            speeds = v if var == "all" else vs
            f, z = data["damping_modes"][(tab, var)]
            for sp, st in zip(speeds, stats):
                L.append(_band_row(label, sp, st, f"{f:.2f} / {z:.2f}"))
        for sp, st in zip(v, r.get(f"fe_{tab}", ())):
            L.append(_band_row(FE_LABEL, sp, st, "(waves)"))
        L.append("")
    cal = [(tab, "cal" if tab == "3.2" else f"cal_{tab}") for tab in data["cases"]]
    top = {tab: [_largest(st["bands"]) for sp, st in zip(v, r[key]) if sp >= 250.0] for tab, key in cal}
    L += ["Largest band of the calibrated set at 250–300 km/h: "
          + "; ".join(f"Table {tab}'s case {', '.join(names)}" for tab, names in top.items()) + ".", ""]
    if all(f"fe_{tab}" in r for tab in data["cases"]):
        L += _against_fe(data)
    return L


def _band_row(label: str, speed: float, st: dict, mode: str) -> str:
    b = st["bands"]
    return _row([label, f"{speed:g}", f"{st['std']:.2f}", *[f"{100 * b[n]:.0f} %" for n in BAND_NAMES],
                 _largest(b), mode])


def _pct_range(xs) -> str:
    lo, hi = 100 * min(xs), 100 * max(xs)
    return f"{lo:.0f} %" if round(lo) == round(hi) else f"{lo:.0f}–{hi:.0f} %"


def _against_fe(data: dict) -> list[str]:
    """Lumped against FE, band by band, per catenary: where the first span harmonic stands."""
    r, v, cases = data["res"], data["speeds"], data["cases"]
    hi = [i for i, sp in enumerate(v) if sp >= 250.0]
    L = ["### Lumped against the FE catenary", "",
         f"Rows *{FE_LABEL}*: the calibrated pantograph on the finite-element catenary of the same line "
         "(`catenary = \"fe:<name>\"`, [fe-validation.md](fe-validation.md)): wires with mass, droppers, "
         "waves; the set's pre-sag rule applies, its catenary dashpot does not (it stands in for the waves "
         "the FE catenary carries itself). Same scenario, window, filter and bands as the lumped rows. "
         "Where the variance lies is the wave model's to say, not the lumped model's; the std of the two is "
         "compared in fe-validation.md (chapter 8: the lumped model parts from the FE one near 0.55 of the "
         "wave speed).", "",
         _row(["case", "speed km/h", "v / c", "largest band lumped / FE", "span_1 lumped / FE",
               "dropper lumped / FE", "std N lumped / FE"]), "|---|" + "---:|" * 6]
    for tab, case in cases.items():
        key = "cal" if tab == "3.2" else f"cal_{tab}"
        c = data["catenaries"][case["catenary"]].get("wave_speed")
        for i in hi:
            a, b = r[key][i], r[f"fe_{tab}"][i]
            L.append(_row([f"Table {tab}", f"{v[i]:g}", f"{v[i] / 3.6 / c:.2f}" if c else "",
                           f"{_largest(a['bands'])} / {_largest(b['bands'])}",
                           f"{100 * a['bands']['span_1']:.0f} / {100 * b['bands']['span_1']:.0f} %",
                           f"{100 * a['bands']['dropper']:.0f} / {100 * b['bands']['dropper']:.0f} %",
                           f"{a['std']:.1f} / {b['std']:.1f}"]))
    L.append("")
    by_cat: dict[str, list[str]] = {}
    for tab, case in cases.items():
        by_cat.setdefault(case["catenary"], []).append(tab)
    physics = {"first": [], "not": [], "agree": [0, 0], "lumped_not": [0, 0]}
    for cat, tabs in by_cat.items():
        L.append(_catenary_verdict(data, cat, tabs, hi, physics))
    (a, n), (k, m) = physics["agree"], physics["lumped_not"]
    L += ["", "So the criterion *span_1 the largest band at 250–300 km/h* is the wave model's"
          + (f" on {', '.join(physics['first'])}" if physics["first"] else " nowhere here")
          + (f" and not on {', '.join(physics['not'])}" if physics["not"] else "") + "."
          + (f" Where the wave model puts span_1 first, the lumped model does too in {a} of {n} runs." if n else "")
          + (f" On {', '.join(physics['not'])} the lumped model does not put it first in {k} of {m} runs: that is "
             "the physics, and fitting the lumped model to put span_1 first there would be tuning against the "
             "truth." if physics["not"] else "")
          + " The calibrated set is not refitted for it. The comparison is a test "
          "(`tests/plant_server/validation/test_spectrum_fe.py`: the bands and tolerances it holds are "
          "stated there).", ""]
    return L


def _catenary_verdict(data: dict, cat: str, tabs: list[str], hi: list[int], physics: dict) -> str:
    """One bullet: how often each model puts span_1 first on `cat` at the speeds `hi`, and what
    the wave model says about the criterion there (physics: catenaries by verdict, filled in)."""
    r, v = data["res"], data["speeds"]
    c = data["catenaries"][cat].get("wave_speed")
    runs = [(t, i) for t in tabs for i in hi]
    fe = [r[f"fe_{t}"][i]["bands"] for t, i in runs]
    lumped = [r["cal" if t == "3.2" else f"cal_{t}"][i]["bands"] for t, i in runs]
    fe_first = sum(_largest(b) == "span_1" for b in fe)
    lumped_first = sum(_largest(b) == "span_1" for b in lumped)
    over = sum(a["span_1"] > b["span_1"] for a, b in zip(lumped, fe))
    cases_txt = " and ".join(f"Table {t}" for t in tabs)
    text = (f"- **{cat}** ({cases_txt}'s cases, 250–300 km/h): the FE catenary puts span_1 first in "
            f"{fe_first} of {len(fe)} runs (its largest bands: {', '.join(sorted({_largest(b) for b in fe}))}; "
            f"span_1 {_pct_range([b['span_1'] for b in fe])} of the variance), the lumped one in {lumped_first} "
            f"of {len(lumped)} (span_1 {_pct_range([b['span_1'] for b in lumped])}). The lumped span_1 share is "
            f"above the FE one in {over} of {len(fe)} runs"
            + (": the lumped catenary over-states the first span harmonic against the wave model (the thesis "
               "compares its own lumped models with an FE program on that harmonic: chapter 8, figures 8.7 "
               "and 8.11)." if over * 2 > len(fe) else "."))
    both = sum(_largest(a) == "span_1" == _largest(b) for a, b in zip(lumped, fe))
    physics["agree"][0] += both
    physics["agree"][1] += fe_first
    if fe_first == 0:
        physics["not"].append(cat)
        physics["lumped_not"][0] += len(lumped) - lumped_first
        physics["lumped_not"][1] += len(lumped)
        return text + " The first span harmonic is not where this catenary's variance lies in the wave model."
    on = sorted({v[i] for (t, i), b in zip(runs, fe) if _largest(b) == "span_1"})
    physics["first"].append(cat if fe_first == len(fe) else f"{cat} at {', '.join(f'{sp:g}' for sp in on)} km/h")
    if fe_first == len(fe):
        return text + " The wave model puts span_1 first at every one of these speeds."
    off = sorted({v[i] for (t, i), b in zip(runs, fe) if _largest(b) != "span_1"})
    where = ", ".join(f"{sp:g} km/h" + (f" ({sp / 3.6 / c:.2f} of the wave speed)" if c else "") for sp in off)
    return text + (f" The wave model puts span_1 first except at {where}, above the {LUMPED_WAVE_FRACTION:g} "
                   "of the wave speed up to which a lumped catenary agrees with the waves "
                   "(`plant_server/analysis/validity.py`)."
                   if c and all(sp / 3.6 / c > LUMPED_WAVE_FRACTION for sp in off)
                   else f" The wave model puts span_1 first except at {where}.")
