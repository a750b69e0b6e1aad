"""Errors raised at the edge of the library, before any tracing."""



class ParameterError(ValueError):
    """A parameter is invalid. The message names the field and the rule it breaks."""

    def __init__(self, field: str, rule: str, value=None):
        self.field = field
        self.rule = rule
        self.value = value
        msg = f"{field}: {rule}"
        if value is not None:
            msg += f" (got {value!r})"
        super().__init__(msg)


class VehicleFileError(ValueError):
    """A vehicle TOML file cannot be read: syntax, unknown or missing keys, wrong types."""

    def __init__(self, path, field: str | None, rule: str):
        self.path = str(path)
        self.field = field
        self.rule = rule
        where = f"{self.path}: {field}" if field else self.path
        super().__init__(f"{where}: {rule}")


class StoreError(ValueError):
    """A result store cannot be used: a folder of another configuration or of foreign
    files (refused, never overwritten), or a write that failed part-way."""

    def __init__(self, path, rule: str):
        self.path = str(path)
        self.rule = rule
        super().__init__(f"{self.path}: {rule}")


class PhysicsWarning(UserWarning):
    """A value is legal but physically odd for a REMUS-like vehicle (a cross-flow drag that
    pushes, rudders ahead of the centre of buoyancy, a speed far beyond the coefficients'
    range). The message names the field; the computation goes on."""


_warned: set[str] = set()


def physics_warning(message: str) -> None:
    """A `PhysicsWarning` with `message`, once per process (a vehicle is checked at every
    entry point it passes; the user needs to read it once)."""
    import warnings

    if message in _warned:
        return
    _warned.add(message)
    warnings.warn(message, PhysicsWarning, stacklevel=3)
