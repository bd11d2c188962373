"""The static FE catenary (plant_server/models/fe/static.py) against truths from outside it:
string statics in closed form, the two-string rule of thumb, the thesis's qualitative
statements, the data file's geometry."""

from __future__ import annotations


import numpy as np
import pytest

from plant_server.models.fe import static as fe_static, static_cache as fe_static_cache
from plant_server.models.fe.stitched import G
from plant_server.models.fe.static import load_catenary_params, static_catenary
from plant_server.models.fe.strings import FIXED, SpringNetwork, compliance_at

NAMES = ["SYT 7.0/9.8", "SYT 15/15"]


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    """Every test uses a private disk cache, never ~/.cache."""
    monkeypatch.setenv("PANTOCOSIM_CACHE", str(tmp_path_factory.getbasetemp() / "fe_cache"))


@pytest.fixture(scope="module")
def cats(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PANTOCOSIM_CACHE", str(tmp_path_factory.mktemp("fe_cache_module")))
        return {name: static_catenary(name) for name in NAMES}


def _string_compliance(L, T, a):
    return a * (L - a) / (T * L)


# ---- the string elements, against closed-form statics ---------------------------------


def test_single_string_point_compliance_is_exact():
    rng = np.random.default_rng(7)
    L, T = 47.3, 12_345.0
    x = np.concatenate(([0.0], np.sort(rng.uniform(0.0, L, 60)), [L]))
    dofs = np.full(x.size, FIXED)
    dofs[1:-1] = np.arange(x.size - 2)
    net = SpringNetwork(x.size - 2)
    net.add_string(dofs, x, T)
    got = compliance_at(net.stiffness(), dofs[1:-1])
    np.testing.assert_allclose(got, _string_compliance(L, T, x[1:-1]), rtol=1e-9, atol=0.0)


def test_two_strings_with_rigid_droppers_act_as_one_string():
    L, T1, T2, n = 60.0, 9_800.0, 7_000.0, 41
    x = np.linspace(0.0, L, n)
    inner = np.arange(n - 2)
    d1 = np.concatenate(([FIXED], inner, [FIXED]))
    d2 = np.concatenate(([FIXED], inner + n - 2, [FIXED]))
    net = SpringNetwork(2 * (n - 2))
    net.add_string(d1, x, T1)
    net.add_string(d2, x, T2)
    net.add_springs(inner, inner + n - 2, 1e10)  # a (nearly) rigid dropper at every node
    got = compliance_at(net.stiffness(), inner)
    np.testing.assert_allclose(got, _string_compliance(L, T1 + T2, x[1:-1]), rtol=1e-6)
    # and the lower string alone would be much softer: the droppers do the work
    assert np.all(_string_compliance(L, T1, x[1:-1]) > 1.5 * got)


# ---- the catenary, against the rule of thumb and the thesis's statements ---------------


@pytest.mark.parametrize("name", NAMES)
def test_mid_span_near_two_string_estimate_and_stiffer_at_supports(cats, name):
    cat = cats[name]
    p = cat.params
    estimate = 4.0 * (p["contact_tension"] + p["messenger_tension"]) / p["span"]
    mid = cat.k_at(0.5 * cat.span)
    assert abs(mid / estimate - 1.0) < 0.20, (mid, estimate)
    assert cat.k[0] > 1.15 * mid and cat.k[-1] > 1.15 * mid
    assert cat.k_min > 0.0 and np.all(np.isfinite(cat.k))


def test_high_tension_catenary_is_stiffer(cats):
    assert cats["SYT 15/15"].k_mean > 1.2 * cats["SYT 7.0/9.8"].k_mean
    assert cats["SYT 15/15"].k_min > cats["SYT 7.0/9.8"].k_min


@pytest.mark.parametrize("name", NAMES)
def test_stiffness_is_periodic_and_symmetric(cats, name):
    cat = cats[name]
    assert abs(cat.k[0] / cat.k[-1] - 1.0) < 0.01
    assert np.max(np.abs(cat.k / cat.k[::-1] - 1.0)) < 0.03  # both dropper layouts are symmetric
    drops = np.asarray(cat.params["dropper_positions"])
    np.testing.assert_allclose(drops + drops[::-1], cat.span, rtol=1e-12)


def test_stitch_wire_lowers_the_stiffness_variation():
    """Thesis 2.2.1: with the stitch, the variation due to the droppers across the support is lower."""
    base = load_catenary_params("SYT 15/15")
    stitched = static_catenary(base, points=261)
    plain = static_catenary({**base, "stitch_length": 0.0}, points=261)
    assert stitched.variation < plain.variation - 0.05
    assert stitched.k[0] < plain.k[0]


def test_end_effects_do_not_reach_the_central_span():
    base = load_catenary_params("SYT 7.0/9.8")
    k5 = static_catenary(base, spans=5, points=241).k
    k7 = static_catenary(base, spans=7, points=241).k
    assert np.max(np.abs(k5 / k7 - 1.0)) < 1e-4


def test_dropper_points_are_stiffer_than_between_droppers(cats):
    cat = cats["SYT 15/15"]
    d = np.asarray(cat.params["dropper_positions"])
    for a, b in zip(d[1:-2], d[2:-1]):  # the bays hung from the messenger
        assert cat.k_at(0.5 * (a + b)) < min(cat.k_at(a), cat.k_at(b))


# ---- pre-sag -----------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_presag_mid_span_and_supports(cats, name):
    cat = cats[name]
    design = -cat.params["presag"]
    assert abs(cat.w_at(0.5 * cat.span) / design - 1.0) < 0.10
    assert abs(cat.w[0]) < 1e-12 and abs(cat.w[-1]) < 1e-12
    assert np.all(cat.w <= 1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_presag_scallops_are_the_string_sag_under_its_weight(cats, name):
    """Between held points a, b: w = chord + (-q (x-a)(b-x) / (2 T)), q = m g."""
    cat = cats[name]
    p = cat.params
    L, sag = cat.span, p["presag"]
    held = np.concatenate(([0.0], p["dropper_positions"], [L]))
    held_w = -4.0 * sag * (held / L) * (1.0 - held / L)
    q = p["contact_mass"] * G
    chord = np.interp(cat.x, held, held_w)
    j = np.clip(np.searchsorted(held, cat.x, side="right") - 1, 0, held.size - 2)
    a, b = held[j], held[j + 1]
    expected = chord - q * (cat.x - a) * (b - cat.x) / (2.0 * p["contact_tension"])
    np.testing.assert_allclose(cat.w, expected, rtol=1e-9, atol=1e-12)
    assert np.min(cat.w - chord) < -0.005  # the scallops are there (~9 mm over 9 m bays)


# ---- API, caching, determinism -------------------------------------------------------------


def test_unknown_name_lists_known_names():
    with pytest.raises(ValueError) as err:
        load_catenary_params("SYT 99/99")
    assert "SYT 15/15" in str(err.value) and "SYT 7.0/9.8" in str(err.value)
    with pytest.raises(ValueError):
        static_catenary("nope")


def test_params_and_grid(cats):
    cat = cats["SYT 7.0/9.8"]
    assert cat.params["span"] == 60.0 and cat.params["zigzag"] == 0.30
    np.testing.assert_allclose(cat.params["dropper_positions"], [3, 12, 21, 30, 39, 48, 57])
    np.testing.assert_allclose(cats["SYT 15/15"].params["dropper_positions"],
                               [5, 14.1, 23.3, 32.5, 41.7, 50.9, 60])
    assert cat.x.size == cat.k.size == cat.w.size == 521
    assert cat.x[0] == 0.0 and cat.x[-1] == cat.span
    assert cat.k_min <= cat.k_mean <= cat.k_max and 0.0 < cat.variation < 1.0
    with pytest.raises(ValueError):
        cat.k[0] = 1.0  # the cached arrays are read-only


def test_bad_parameters_are_rejected():
    base = load_catenary_params("SYT 15/15")
    with pytest.raises(ValueError, match="dropper_spacing"):
        static_catenary({**base, "dropper_spacing": [9.0, 9.0]})
    with pytest.raises(ValueError, match="missing"):
        static_catenary({k: v for k, v in base.items() if k != "contact_tension"})
    with pytest.raises(ValueError, match="spans"):
        static_catenary(base, spans=4)


def test_disk_cache_is_bit_identical_and_a_corrupt_file_is_recomputed(tmp_path, monkeypatch):
    monkeypatch.setenv("PANTOCOSIM_CACHE", str(tmp_path))
    fe_static.clear_memory_cache()
    first = static_catenary("SYT 15/15")  # its cost: python bench/fe_static.py
    # two models: the level wire (its k(x) sets the pre-sag of the design rule) and the sagged one
    files = sorted(tmp_path.glob("fe_static-*.npz"), key=lambda f: f.stat().st_mtime_ns)
    assert len(files) == 2 and not list(tmp_path.glob("*.tmp"))
    files = files[1:]

    real_compute = fe_static.compute
    calls = []

    def must_not_run(key):
        raise AssertionError("recomputed although cached on disk")

    fe_static.clear_memory_cache()
    monkeypatch.setattr(fe_static, "compute", must_not_run)
    again = static_catenary("SYT 15/15")
    for name in ("x", "k", "w"):
        assert getattr(again, name).tobytes() == getattr(first, name).tobytes()

    files[0].write_bytes(b"PK\x03\x04 this is not a valid npz file")
    fe_static.clear_memory_cache()
    monkeypatch.setattr(fe_static, "compute", lambda key: calls.append(key) or real_compute(key))
    healed = static_catenary("SYT 15/15")
    assert len(calls) == 1
    assert healed.k.tobytes() == first.k.tobytes() and healed.w.tobytes() == first.w.tobytes()
    assert fe_static_cache.load(calls[0]) is not None  # rewritten, readable again
    fe_static.clear_memory_cache()


def test_results_are_deterministic():
    table, _ = fe_static.resolve_presag(load_catenary_params("SYT 7.0/9.8"))
    key = fe_static.canonical_key(fe_static.normalise_params(table), 5, 521)
    a, b = fe_static.compute(key), fe_static.compute(key)
    for u, v in zip(a, b):
        assert u.tobytes() == v.tobytes()


def test_explicit_dropper_positions_take_the_same_path():
    base = load_catenary_params("SYT 15/15")
    derived = static_catenary(base, points=131)
    explicit = {k: v for k, v in base.items() if k not in ("dropper_spacing", "dropper_from_support")}
    explicit["dropper_positions"] = derived.params["dropper_positions"]
    again = static_catenary(explicit, points=131)
    assert again.k.tobytes() == derived.k.tobytes()
    moved = static_catenary({**explicit, "dropper_positions": [5.0, 14.1, 23.3, 30.0, 41.7, 50.9, 60.0]},
                            points=131)
    assert moved.k_at(30.0) > derived.k_at(30.0)  # a dropper now stiffens x = 30 m
