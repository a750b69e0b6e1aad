"""The package's version, in a module of its own: the package face (`remus_jax.__version__`)
and the Monte Carlo store (which records it) both import it from here."""

__version__ = "0.2.0"
