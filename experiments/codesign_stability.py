"""Beyond the paper: does straight-line stability pay under an autopilot, and how much? (remus_jax.reproduce.codesign_stability)

    python experiments/codesign_stability.py [--out DIR]
"""

from remus_jax.reproduce import experiment_main

if __name__ == "__main__":
    experiment_main("codesign_stability")
