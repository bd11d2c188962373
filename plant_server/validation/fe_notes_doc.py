"""docs/fe-validation.md's closing sections about the FE plant itself: how parameter sets and
the run length apply to it, how its compiled step is arranged, and the values not in the data."""

from __future__ import annotations

__all__ = ["plant_notes", "several_pantographs", "representative_values"]


def plant_notes(data) -> str:
    """Parameter sets and run length on the FE catenary; the compiled step."""
    n = data["model"].n
    return f"""## Parameter sets and run length on the FE catenary

- **A parameter set's `[catenary]` rules** (a calibrated set's, e.g.
  `plant_server/data/thesis-2mass-calibrated.toml`): the pre-sag rules (`presag_design_force`,
  `presag`) shape the FE catenary's design state on the SYT catenaries as they shape the lumped
  k(x) and w(x); the lumped dashpot (`damping`, `damping_factor`) is not applied, because it
  stands in for the waves that the FE catenary carries itself (its own damping is Rayleigh's).
  run.json's `plant.model.catenary.parameter_set_rules` says what was applied and what not, with
  the reason; the scenario's own `[plant.catenary_params]` win, as on the lumped plant. On
  `fe:en50318` a rule that would change the reference model's pre-sag is refused
  (`tests/plant_server/plants/test_fe_parameter_sets.py`).
- **Sized to the run**: without `catenary_params.spans` the model has as many spans as the run's
  distance needs (its end position rounded up to whole spans, speed profiles included; at least
  the catenary's default of 10, at most 100). The EN 50318 case's 600 m keep their 10 spans; the
  thesis cases' 725 m on `fe:SYT 7.0/9.8` get 13
  (`plant-server run scenarios/thesis/syt7-open-50N.toml --set 'plant.catenary="fe:SYT 7.0/9.8"'`
  runs as it is).
- **The lumped plant's limit**: a lumped run faster than 0.6 of its catenary's contact-wire wave
  speed (the thesis's lumped-vs-FE agreement limit) warns on the console and in summary.json's
  `validity` block, naming the FE catenary (`plant_server/analysis/validity.py`).

## The step, compiled

The step runs in C where a C compiler was there at install (optional; the numpy/LAPACK twin in
`models/fe/kernel.py` and step.py's Python small system run otherwise, and under
`PANTOCOSIM_PURE_PYTHON=1`): `models/fe/_fekernel.c`, the large linear part (the catenary's {n}
dofs on EN 50318), and `models/fe/_fesmall.c`, the small system. The same equations, arranged
for speed:

- **No product with K.** With S = s_K K + s_M M (s_K = 1 + a1 beta, s_M = a0 + a1 alpha), the
  right-hand side b = M w_m + K w_k gives S^-1 b = S^-1 M (w_m - s_M/s_K w_k) + w_k / s_K.
- **A unit-diagonal factor.** S = U^T U = W^T D^2 W with W = D^-1 U: each row of the two
  substitutions waits for the one before by one multiply-subtract, and the band product with M
  is fused into the forward pass.
- **The contact load's response on a window.** G = S^-1 g(x) decays exponentially away from
  the contact point (a0 M dominates S at a 1 ms step): it is computed on the rows where it is
  above 1e-30 of its peak (a few metres), exactly 0 elsewhere.
- **The small system in one call**: the pantograph's load, the contact / slack-dropper / stop
  system iterated over its active sets (Gaussian elimination with partial pivoting, as numpy's
  solve), the pantograph's update; no allocation (the stepper's arrays).

Compiled against the twin (`tests/plant_server/models/fe/test_fe_kernel.py`): over 2000 steps
at 300 km/h with slack droppers the contact force agrees within 1e-6 N and the catenary within
1e-10 m; through a rolling head's stops the active sets are the same at every step; u0 and G
equal LAPACK's direct solves to 1e-12 relative, at the model's ends too (`python
bench/fe_plant.py` prints the EN 50318 quantities of both).

"""


def several_pantographs(data) -> str:
    """Where the page of several pantographs on one catenary is (written from its tests, not here)."""
    return ("## Several pantographs on one catenary\n\n"
            "A train's pantographs on the same wires (issue #27), their step, its checks against truths outside\n"
            "the multi-contact algebra and the shipped two-pantograph scenarios' figures:\n"
            "[fe-several-pantographs.md](fe-several-pantographs.md).\n\n")


def representative_values(data) -> str:
    """The values the data does not give, and what stands in for them."""
    q = data["params_syt"]
    return ("## Values not in the data\n\n"
            "- SYT catenaries: bending stiffness scaled from the EN 50318 wires by the square of the mass per "
            f"length (same material, I ~ A^2): SYT 15/15 CW EI = {q['contact_EI']:.0f} N m^2, MW EI = {q['messenger_EI']:.0f} N m^2; "
            f"stitch wire {q['stitch_mass']:g} kg/m (Bz 35 mm^2); damping ratio {q['damping_ratio']:g} as EN 50318; dropper and "
            "steady-arm stiffness and the fixed messenger supports as the static model (models/fe/static.py) has them.\n"
            "- EN 50318: the data gives no stagger; 0.3 m is used (it only feeds the `stagger` output, the "
            "reference pantograph does not roll).\n"
            "- No point masses (clamps, steady arms) anywhere: the data has none.\n")
