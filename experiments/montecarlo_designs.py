"""Beyond the paper: Monte Carlo of currents, the nominal rudder against a straight-line-stable one.
(remus_jax.reproduce.montecarlo_designs)

    python experiments/montecarlo_designs.py [--out DIR]
"""

from remus_jax.reproduce import experiment_main

if __name__ == "__main__":
    experiment_main("montecarlo_designs")
