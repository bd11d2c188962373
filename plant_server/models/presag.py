"""Pre-sag: one meaning (metres: the contact wire's depth at mid-span below the supports)
and one design rule (the thesis, 2.2.2: pre-sag is put in to reduce the stiffness
variation at mid-span).

Under a constant force F the contact point rises by F / k(x), more at mid-span (soft) than
at a support (stiff). A pre-sag p at mid-span levels that path when
p = F_d (1/k_mid - 1/k_support): `presag_design_force` F_d [N] in a catenary table asks for
the pre-sag that levels the path under F_d, `presag` [m] gives it directly; a scenario
that gives either replaces the data file's choice (catenary.merge_params).
"""
from __future__ import annotations

__all__ = ["DESIGN_FORCE", "presag_for_design_force"]

DESIGN_FORCE = "presag_design_force"


def presag_for_design_force(force: float, k_mid: float, k_support: float) -> float:
    """The mid-span pre-sag [m] that levels the static uplift F/k(x) between a support and
    mid-span under the design force F: F (1/k_mid - 1/k_support)."""
    return float(force) * (1.0 / k_mid - 1.0 / k_support)
