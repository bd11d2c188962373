"""Modal analysis of the dynamic FE catenary: its lowest vertical eigenfrequencies.

    f = eigenfrequencies(fe_catenary_params("SYT 7.0/9.8"))   # Hz, ascending: 0.771, 0.780, ...
    f1 = lowest_mode_hz("SYT 7.0/9.8")                        # cached in memory and on disk

K phi = (2 pi f)^2 M phi on the FE plant's own reduced matrices (models/fe/model.py: the
wires as tensioned beams, droppers as linear bars, steady arms, supports; undamped, about
the design state, so pre-sag and slack droppers do not enter), solved by scipy's eigsh in
shift-invert mode about 0 with the model's banded Cholesky factor of K. Every dof is
vertical (w, theta), so every mode is a vertical mode.

What the lowest modes look like (docs/fe-validation.md): a band of `spans` modes per
string mode of a span. At its top, neighbouring spans move in opposition and the supports
are nodes: a string of the two wires' tension and mass, sqrt((T_c + T_m) / (rho_c + rho_m))
/ (2 L). At its bottom, the lowest mode, all spans move together and the contact wire
moves at the supports too (only a soft steady arm holds it there), which lowers it.

Disk cache as the static results (models/fe/static_cache.py, kind "fe_modes"): the
first band takes seconds to solve on a 10-span model.
"""

from __future__ import annotations

import functools
import json
import math

import numpy as np

from plant_server.models.fe import static_cache

MODES_VERSION = "fe_modes/1"
CACHE_KIND, CACHE_NAMES = "fe_modes", ("f",)
# lumped-plant catenary keys the FE modal model has no use for: the lumped dashpot and the
# pre-sag (it shapes the design state, not the linear K and M)
NOT_MODAL = ("damping", "damping_factor", "presag", "presag_design_force")

__all__ = ["eigenfrequencies", "lowest_mode_hz", "band", "band_key", "clear_memory_cache", "string_rule_hz", "MODES_VERSION"]


def eigenfrequencies(p: dict, count: int | None = None) -> np.ndarray:
    """The `count` lowest eigenfrequencies [Hz] (default: one per span, the first band) of the
    FE catenary with parameter dict `p` (models/fe/params.fe_catenary_params)."""
    import scipy.sparse.linalg as sla

    from plant_server.models.fe.model import fe_model

    model = fe_model(p)
    count = int(p["spans"]) if count is None else int(count)
    if not 1 <= count < model.n - 1:
        raise ValueError(f"eigenfrequencies: count must be 1..{model.n - 2}, got {count}")
    solve = model.static.solve  # K^-1 (the shift is 0): the banded Cholesky the plant built
    op = sla.LinearOperator(model.K.shape, matvec=lambda b: solve(np.asarray(b, dtype=float).ravel()),
                            dtype=float)
    lam = sla.eigsh(model.K, k=count, M=model.M, sigma=0.0, which="LM", OPinv=op, return_eigenvectors=False)
    return np.sort(np.sqrt(np.abs(lam))) / (2.0 * math.pi)


def string_rule_hz(p: dict) -> float:
    """First string mode of a span of the two wires together: sqrt((T_c + T_m)/(rho_c + rho_m)) / 2L."""
    tension = p["contact_tension"] + p["messenger_tension"]
    mass = p["contact_mass"] + p["messenger_mass"]
    return math.sqrt(tension / mass) / (2.0 * p["span"])


def _modal_params(name: str, catenary_params: dict | None) -> dict:
    from plant_server.models.fe.params import fe_catenary_params

    given = {k: v for k, v in (catenary_params or {}).items() if k not in NOT_MODAL}
    try:
        return fe_catenary_params(name, given)
    except ValueError as exc:
        raise ValueError(f"catenary {name!r}: its modal analysis (the FE model) cannot take these "
                         f"parameters ({exc}); give the mode explicitly (catenary_mode_hz)") from None


def band_key(p: dict) -> str:
    """The band's cache key (memory and disk, static_cache) for modal parameters `p`."""
    return json.dumps({"p": p, "model": MODES_VERSION}, sort_keys=True, separators=(",", ":"), default=str)


@functools.lru_cache(maxsize=32)
def _band(key: str) -> np.ndarray:
    arrays = static_cache.load(key, CACHE_KIND, CACHE_NAMES)
    if arrays is None:
        arrays = (eigenfrequencies(json.loads(key)["p"]),)
        static_cache.store(key, arrays, CACHE_KIND, CACHE_NAMES)
    f = arrays[0]
    f.flags.writeable = False  # shared through the memory cache
    return f


def clear_memory_cache() -> None:
    """Empty band's memory cache (the disk cache stays: the next call reads it)."""
    _band.cache_clear()


def band(name: str, catenary_params: dict | None = None) -> np.ndarray:
    """The first band (one eigenfrequency per span, Hz, ascending) of FE catenary `name`
    ('SYT 7.0/9.8', 'SYT 15/15', 'en50318', 'fe:' prefix optional) with the FE plant's
    settings (10 spans) and `catenary_params` (lumped-only keys are ignored), cached."""
    return _band(band_key(_modal_params(name.removeprefix("fe:"), catenary_params)))


def lowest_mode_hz(name: str, catenary_params: dict | None = None) -> float:
    """The lowest vertical eigenfrequency [Hz] of FE catenary `name` (see band)."""
    return float(band(name, catenary_params)[0])
