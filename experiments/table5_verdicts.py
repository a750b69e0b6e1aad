"""Both presets: x0 is a saddle; two mirror stable turning equilibria. (remus_jax.reproduce.table5_verdicts)

    python experiments/table5_verdicts.py [--out DIR]
"""

from remus_jax.reproduce import experiment_main

if __name__ == "__main__":
    experiment_main("table5_verdicts")
