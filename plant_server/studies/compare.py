"""Lumped against FE (plant-server study): the same controller, model, actuator and speed run
on a lumped catenary ('SYT 15/15') and on its FE counterpart ('fe:SYT 15/15'), their
reductions against passive side by side: how much of a result designed on the lumped model
survives the catenary's wave dynamics."""
from __future__ import annotations

from typing import Mapping, Sequence

__all__ = ["lumped_vs_fe_table"]

PAIRED = (("std_reduction_pct", "std red. [%]", "+.1f"), ("std_unfiltered_reduction_pct", "unf. red. [%]", "+.1f"),
          ("head_pp_reduction_pct", "head pp red. [%]", "+.1f"), ("control_rms", "u RMS [N]", ".1f"))


def lumped_vs_fe_table(rows: Sequence[Mapping], baseline: str = "passive") -> str:
    """Markdown: a line per (controller, model, actuator, speed, catenary) run on both plants."""
    ok = [r for r in rows if r.get("status") == "ok" and not r.get("sweep") and not r.get("variant")]
    fe = {(r["controller"], r["model"], r["actuator"], r["speed"], str(r["catenary"]).removeprefix("fe:")): r
          for r in ok if str(r["catenary"]).startswith("fe:")}
    lines = []
    for r in ok:
        key = (r["controller"], r["model"], r["actuator"], r["speed"], r["catenary"])
        if str(r["catenary"]).startswith("fe:") or r["controller"] == baseline or key not in fe:
            continue
        f = fe[key]
        cells = [r["controller"], r["model"], r["actuator"], f"{r['speed']:g}", r["catenary"],
                 f"{r['std']:.2f} / {f['std']:.2f}" if r.get("std") is not None and f.get("std") is not None else ""]
        for k, _, spec in PAIRED:
            a, b = r.get(k), f.get(k)
            cells.append(f"{'' if a is None else format(a, spec)} / {'' if b is None else format(b, spec)}")
        cells.append(" ".join(f"{where} {r_['flags']}" for where, r_ in (("lumped", r), ("FE", f)) if r_.get("flags")))
        lines.append("| " + " | ".join(cells) + " |")
    if not lines:
        return ""
    head = ["controller", "model", "actuator", "speed [km/h]", "catenary", "std [N] lumped / FE"] + \
           [f"{h} lumped / FE" for _, h, _ in PAIRED] + ["flags"]
    return "\n".join(["| " + " | ".join(head) + " |", "|" + "|".join("---" if i < 5 else "---:" for i in range(len(head)))
                      + "|"] + lines)
