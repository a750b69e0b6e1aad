"""Beyond the paper: what straight-line stability costs in turning (spiral curve, turning circle, zig-zag, pull-out, IMO criteria). (remus_jax.reproduce.manoeuvres)

    python experiments/manoeuvres.py [--out DIR]
"""

from remus_jax.reproduce import experiment_main

if __name__ == "__main__":
    experiment_main("manoeuvres")
