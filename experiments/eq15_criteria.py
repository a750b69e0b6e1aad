"""The two quantities of Eq. 15 for both presets. (remus_jax.reproduce.eq15_criteria)

    python experiments/eq15_criteria.py [--out DIR]
"""

from remus_jax.reproduce import experiment_main

if __name__ == "__main__":
    experiment_main("eq15_criteria")
