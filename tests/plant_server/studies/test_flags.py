"""The MEAN flag: a row whose mean contact force is more than 3 % from its baseline's."""
from plant_server.studies.flags import FLAG_MEAN, MEAN_FLAG_PCT, flagged
from plant_server.studies.table import add_reductions, flag_warnings


def row(controller, mean, std=10.0, **kw):
    return {"scenario": f"{controller}_{mean}", "controller": controller, "model": "m", "speed": 200.0,
            "catenary": "c", "actuator": "frame", "status": "ok", "mean": mean, "std": std, **kw}


def test_a_mean_force_off_the_baselines_is_flagged_and_warned():
    assert MEAN_FLAG_PCT == 3.0
    rows = add_reductions([row("passive", 100.0), row("lqr", 96.9, 8.0), row("lqr-tv", 97.1, 8.0),
                           row("pd", 103.5, 9.0)])
    flags = {r["controller"]: r["flags"] for r in rows}
    assert flags == {"passive": None, "lqr": FLAG_MEAN, "lqr-tv": None, "pd": FLAG_MEAN}
    assert flagged(rows[1], FLAG_MEAN) and not flagged(rows[2], FLAG_MEAN)
    warnings = flag_warnings(rows)
    assert len(warnings) == 2 and "lqr_96.9" in warnings[0] and "-3.1 %" in warnings[0]
    assert "not like for like" in warnings[1]


def test_each_pantograph_of_a_grouped_row_is_compared():
    g = {"groups": ["lead", "trail"]}
    rows = add_reductions([row("passive", None, None, **g, **{"lead.mean": 100.0, "trail.mean": 110.0}),
                           row("lqr", None, None, **g, **{"lead.mean": 99.0, "trail.mean": 100.0})])
    assert rows[1]["flags"] == FLAG_MEAN and rows[1]["mean_reasons"].startswith("trail: ")
