"""The six-degree-of-freedom model of the REMUS 100 (docs/sixdof.md): the compiled model
(`_model`), its vector field written once (`_field`) and its integration (`_simulate`).
Public through `remus_jax.sixdof`."""
