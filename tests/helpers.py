import remus_jax as rj


def vehicle_from_params(p, rudder=None):
    """A package vehicle with the totals `p` (a dict as in tests/reference.py)."""
    return rj.Vehicle.from_totals(rudder=rudder or rj.nominal_rudder(), **p)
