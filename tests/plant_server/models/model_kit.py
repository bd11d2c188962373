"""What the model tests share: a plant kicked off its equilibrium, and scipy's reference."""
from scipy.integrate import solve_ivp

from plant_server.models.pantograph.dynamics import rhs
from plant_server.plants.lumped import make_plant

SMOOTH = {"alpha": 0.3, "zigzag": 0.3}  # analytic catenary: varying stiffness and stagger


def kicked_plant(model, dt=1e-3, substeps=1, catenary_params=None, preload=60.0):
    """The plant at x0 = 1 m, 250 km/h on the analytic catenary, its head kicked (0.05 m/s,
    and 0.1 rad/s of roll where it rolls): every mode moving, no contact loss."""
    plant = make_plant(model=model, catenary="analytic", catenary_params=catenary_params or SMOOTH,
                       speed_kmh=250.0, x0=1.0, dt=dt, substeps=substeps, preload=preload)
    plant.reset()
    state, names = list(plant.state), plant.chain.state_names
    state[names.index("vz_head")] += 0.05
    if "roll_rate" in names:
        state[names.index("roll_rate")] += 0.1
    plant.state = state
    return plant


def reference(plant, t_end):
    """scipy's DOP853 at rtol 1e-10, atol 1e-12 from the plant's state to t_end: a dense solution."""
    chain, cat, speed = plant.chain, plant.catenary, plant.speed
    sol = solve_ivp(lambda t, s: rhs(t, s, 0.0, chain, cat, speed), (plant.t0, t_end), list(plant.state),
                    method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    assert sol.success
    return sol.sol
