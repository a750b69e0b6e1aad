"""Beyond the paper: one rudder change stable for both coefficient sets. (remus_jax.reproduce.robust_design)

    python experiments/robust_design.py [--out DIR]
"""

from remus_jax.reproduce import experiment_main

if __name__ == "__main__":
    experiment_main("robust_design")
