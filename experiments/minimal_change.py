"""Beyond the paper: the smallest combined change of area and arm, at two margins. (remus_jax.reproduce.minimal_change)

    python experiments/minimal_change.py [--out DIR]
"""

from remus_jax.reproduce import experiment_main

if __name__ == "__main__":
    experiment_main("minimal_change")
