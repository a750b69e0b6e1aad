"""Bifurcation against the rudder arm scale and the area scale (CFD preset). (remus_jax.reproduce.fig14)

    python experiments/fig14.py [--out DIR]
"""

from remus_jax.reproduce import experiment_main

if __name__ == "__main__":
    experiment_main("fig14")
