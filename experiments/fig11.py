"""The calm-water phase portrait (CFD preset). (remus_jax.reproduce.fig11)

    python experiments/fig11.py [--out DIR]
"""

from remus_jax.reproduce import experiment_main

if __name__ == "__main__":
    experiment_main("fig11")
