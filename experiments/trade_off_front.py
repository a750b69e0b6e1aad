"""Beyond the paper: the trade-off of stability against turning, three design families. (remus_jax.reproduce.trade_off_front)

    python experiments/trade_off_front.py [--out DIR]
"""

from remus_jax.reproduce import experiment_main

if __name__ == "__main__":
    experiment_main("trade_off_front")
