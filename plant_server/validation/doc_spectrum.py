"""The spectrum section of docs/validation.md: where the variance of the contact force lies,
per band, on the thesis cases with the calibrated set, and without each damping element
(pure formatting of what validation.build returns; the bands: analysis/bands.py)."""
from __future__ import annotations

from plant_server.analysis.bands import BAND_NAMES

__all__ = ["spectrum_section"]

VARIANT_LABELS = {"all": "calibrated", "nocat": "no catenary damper", "noc2": "no frame damper c2",
                  "noc1": "no head damper c1", "nocontact": "no contact damper"}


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
                b = st["bands"]
                L.append(_row([label, f"{sp:g}", f"{st['std']:.2f}", *[f"{100 * b[n]:.0f} %" for n in BAND_NAMES],
                               _largest(b), f"{f:.2f} / {z:.2f}"]))
        L.append("")
    cal = [(tab, "cal" if tab == "3.2" else f"cal_{tab}") for tab in data["cases"]]
    top = {tab: [_largest(st["bands"]) for sp, st in zip(v, r[key]) if sp >= 250.0] for tab, key in cal}
    L += ["Largest band of the calibrated set at 250–300 km/h: "
          + "; ".join(f"Table {tab}'s case {', '.join(names)}" for tab, names in top.items()) + ".", ""]
    return L
