"""In a steady uniform current: limit cycles in (u, v), drifting turning circles (Eq. 17, 18). (remus_jax.reproduce.fig12_eq17_eq18)

    python experiments/fig12_eq17_eq18.py [--out DIR]
"""

from remus_jax.reproduce import experiment_main

if __name__ == "__main__":
    experiment_main("fig12_eq17_eq18")
