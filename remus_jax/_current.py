"""Currents: the one interface, and today's spatially uniform currents (Eq. 8), steady or
varying in time.

`AbstractCurrent` is the one interface of every current: its earth-frame velocity at a
time and a position (`earth_velocity`), its time derivative and spatial gradient
(`time_derivative`, `gradient`), whether it is `uniform` and `steady`, whether its Eq. 2
terms enter the relative dynamics (`eq2_terms`), and the times at which it has kinks
(where a step-size controller should step exactly). A steady uniform current enters the
kinematics only (docs/theory.md, "Steady uniform current (Eq. 8, Eq. 18)"); any other
adds Eq. 2's terms to the relative dynamics (docs/theory.md, "Non-uniform and unsteady
current (Eq. 2, Eq. 3)"), except a `CurrentPath`, which adds them only when asked
(`eq2=True`). The currents that vary in space (remus_jax.currents) are described in
docs/currents.md.
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._misc import module_repr
from ._validate import check, concrete, float_array, float_field, require_float64, show

__all__ = ["AbstractCurrent", "CalmWater", "Current", "CurrentPath", "Current3D", "as_current", "as_current3",
           "earth_velocity3"]


#: The current speed (m/s) beyond which a `Current` warns: the fastest tidal races.
PLAUSIBLE_CURRENT = 5.0


class AbstractCurrent(eqx.Module):
    """A current: its earth-frame velocity as a function of time and position
    (docs/currents.md, "The interface").

    Subclasses give `earth_velocity(t, position)`. `uniform` (the velocity does not depend on
    the position) and `steady` (nor on the time) say which terms of the dynamics vanish,
    and `eq2_terms` whether the vector field adds any (docs/theory.md, "Non-uniform and
    unsteady current (Eq. 2, Eq. 3)");
    `gradient` and `time_derivative` are by forward-mode AD of `earth_velocity` unless a
    subclass gives them exactly. A uniform current also has `velocity_at(t)`, the form the
    vector fields use today, and `displacement`.
    """

    #: The velocity does not depend on the position (class-level: a property of the kind of current).
    uniform: ClassVar[bool] = True
    #: The velocity does not depend on the time.
    steady: ClassVar[bool] = False

    @property
    def eq2_terms(self) -> bool:
        """Whether the vector field adds this current's Eq. 2 terms to the relative dynamics
        (docs/theory.md, "Non-uniform and unsteady current (Eq. 2, Eq. 3)"): every current
        that is not both steady and uniform. Decided from the current's kind when a program
        is traced, so a steady uniform current gives the kinematics-only field op for op."""
        return not (self.uniform and self.steady)

    @abc.abstractmethod
    def earth_velocity(self, t, position):
        """Earth-frame velocity (m/s) at time `t` (s) and earth-frame position `position`
        (m), a 2-D position `(x_N, y_E)` or a 3-D one `(x_N, y_E, z_D)` on the last axis.

        **Arguments:** `t` a time (s), a scalar or broadcastable against the position's
        leading axes; `position` an array of shape (..., 2) or (..., 3).

        **Returns:** an array of the position's shape: (north, east) velocity for a 2-D
        position, (north, east, down) for a 3-D one."""

    def velocity_at(self, t) -> tuple[Any, Any]:
        """Earth-frame velocity (cx, cy) (m/s) of a uniform current at time `t` (s); a
        current that varies in space has none (a ParameterError: use `earth_velocity`)."""
        _require_uniform(self, "velocity_at(t)")
        c = self.earth_velocity(t, jnp.zeros((2,), dtype=jnp.result_type(float)))
        return c[..., 0], c[..., 1]

    def displacement(self, t_a, t_b) -> tuple[Any, Any]:
        """The water's displacement (m) from `t_a` to `t_b`: the integral of the velocity,
        exact (for the drift of a path, and for the closed-form tails of a path). The
        times have the current's batch shape, optionally followed by more axes (several
        times per current). Defined for the uniform currents that give it in closed form;
        others raise a ParameterError."""
        from ._errors import ParameterError

        raise ParameterError("current", f"{type(self).__name__} has no closed-form displacement (only uniform "
                             "currents with a closed-form integral do)", type(self).__name__)

    def gradient(self, t, position):
        """Spatial gradient G_ij = d c_i / d x_j (1/s) at one point (docs/currents.md,
        "The interface"): forward-mode AD of `earth_velocity` unless a subclass gives it exactly.

        **Arguments:** `t` a time (s); `position` (..., k), k = 2 or 3 (leading axes
        broadcast against `t`).

        **Returns:** an array (..., k, k)."""
        if self.uniform:
            position = jnp.asarray(position)
            k = position.shape[-1]
            shape = jnp.broadcast_shapes(jnp.shape(t), position.shape[:-1]) + (k, k)
            return jnp.zeros(shape, dtype=jnp.result_type(position.dtype, float))
        return _pointwise(lambda t, x: jax.jacfwd(lambda p: self.earth_velocity(t, p))(x), "(k,k)")(t, position)

    def time_derivative(self, t, position):
        """Partial time derivative d_t c (m/s^2) at fixed position: forward-mode AD of
        `earth_velocity` unless a subclass gives it exactly (zero for a steady current).

        **Arguments:** `t` a time (s); `position` (..., k).

        **Returns:** an array (..., k)."""
        if self.steady:
            position = jnp.asarray(position)
            shape = jnp.broadcast_shapes(jnp.shape(t), position.shape[:-1]) + position.shape[-1:]
            return jnp.zeros(shape, dtype=jnp.result_type(position.dtype, float))
        return _pointwise(lambda t, x: jax.jacfwd(lambda s: self.earth_velocity(s, x))(t), "(k)")(t, position)

    def velocity_and_derivatives(self, t, position):
        """The velocity, its time derivative and its gradient at one point together, as
        the vector field's Eq. 2 terms take them (docs/currents.md, "The interface"):
        `earth_velocity`, `time_derivative` (None for a steady current) and `gradient`,
        unless a subclass evaluates them at once (a `GriddedCurrent`, from one lookup of
        its cell: docs/performance.md,
        "Monte Carlo in a gridded current (`benchmarks/montecarlo_current.py`)").

        **Arguments:** `t` a time (s); `position` (..., k), k = 2 or 3.

        **Returns:** `(velocity (..., k), time derivative (..., k) or None, gradient (..., k, k))`."""
        return (self.earth_velocity(t, position), None if self.steady else self.time_derivative(t, position),
                self.gradient(t, position))

    def __add__(self, other):
        from ._flows import SumCurrent

        if not isinstance(other, AbstractCurrent):
            return NotImplemented
        return SumCurrent((self, other))

    def step_ts(self):
        """Times (s) where the velocity has kinks, for the step-size controller to step
        onto exactly (None: none)."""
        return None

    def batch_axes(self):
        """`jax.vmap` axes of this current over a batch of trajectories: 0 for leaves that
        hold one value per trajectory, None for shared ones (a pytree like the current)."""
        return jax.tree.map(lambda _: None, self)

    def __repr__(self):
        return module_repr(self)  # the numbers, not only dtypes and shapes

    def body(self, psi, t=None):
        """Body-frame current (u_c, v_c) at heading `psi` (Eq. 8): the earth-frame
        velocity rotated into the body frame."""
        cx, cy = self.velocity_at(t)
        c, s = jnp.cos(psi), jnp.sin(psi)
        return cx * c + cy * s, -cx * s + cy * c


class CalmWater(AbstractCurrent):
    """No current (what `current=None` means)."""

    steady: ClassVar[bool] = True

    def earth_velocity(self, t, position):
        return _uniform_velocity(self.velocity_at(t), t, position)

    def velocity_at(self, t):
        z = jnp.zeros((), dtype=jnp.result_type(float))
        return z, z

    def displacement(self, t_a, t_b):
        z = jnp.zeros_like(jnp.asarray(t_b) - jnp.asarray(t_a))
        return z, z


class Current(AbstractCurrent):
    """A steady, spatially uniform, irrotational current (Eq. 8).

    **Arguments:** `speed` Uc (m/s, >= 0) and `direction` beta_c (rad): the earth-frame
    direction the water flows *towards*, measured like the heading psi from the earth x
    axis. Use `Current.from_degrees` for a direction in degrees. A batch of currents is a
    `Current` whose leaves have a leading axis (arrays of one shape).
    """

    speed: Any = float_field("current.speed")
    direction: Any = float_field("current.direction")

    steady: ClassVar[bool] = True

    def __check_init__(self):
        # Built before float64 is on, its leaves would stay float32 when used later.
        require_float64("a Current")
        check("current.speed", self.speed, "must be >= 0 (m/s)", lambda v: v >= 0)
        check("current.direction", self.direction, "", None)
        speed = concrete(self.speed)
        if speed is not None and np.any(speed > PLAUSIBLE_CURRENT):
            from ._errors import physics_warning

            physics_warning(f"current.speed = {show(speed)} m/s: faster than any ocean current (the strongest, in "
                            f"tidal races, reach about {PLAUSIBLE_CURRENT:g} m/s); computing on")

    def batch_axes(self):
        axis = 0 if jnp.ndim(self.speed) >= 1 else None
        return jax.tree.map(lambda _: axis, self)

    @classmethod
    def from_degrees(cls, speed, direction_deg) -> "Current":
        """A current of `speed` m/s flowing towards `direction_deg` degrees."""
        require_float64("a Current")
        return cls(speed=speed, direction=jnp.deg2rad(float_array(direction_deg, "direction_deg")))

    @property
    def velocity(self):
        """Earth-frame current velocity (Uc cos beta_c, Uc sin beta_c), m/s, stacked."""
        return jnp.stack(self.velocity_at(None), axis=-1)

    def velocity_at(self, t):
        return self.speed * jnp.cos(self.direction), self.speed * jnp.sin(self.direction)

    def earth_velocity(self, t, position):
        """The same velocity everywhere and at every time (`velocity_at`), as an array of
        the position's shape (zero down component for a 3-D position)."""
        return _uniform_velocity(self.velocity_at(t), t, position)

    def displacement(self, t_a, t_b):
        dt = jnp.asarray(t_b) - jnp.asarray(t_a)
        cx, cy = self.velocity_at(None)
        return _trailing(cx, dt) * dt, _trailing(cy, dt) * dt

    def body(self, psi, t=None):
        # Uc cos(beta_c - psi), Uc sin(beta_c - psi): Eq. 8 as the paper writes it.
        rel = self.direction - psi
        return self.speed * jnp.cos(rel), self.speed * jnp.sin(rel)


class CurrentPath(AbstractCurrent):
    """A spatially uniform current that varies in time, linearly interpolated between the
    nodes of a uniform time grid and held constant outside it.

    **Arguments:** `t0` the first node's time (s); `dt` the node spacing (s, > 0); `cx`,
    `cy` the earth-frame velocity components (m/s) at the nodes `t0 + k dt`, on their
    last axis: shape (n_nodes,) for one path, (n, n_nodes) for one path per trajectory.

    `eq2` (default False; static): whether the vector field adds the current's Eq. 2
    term, the water's acceleration (docs/theory.md, "Non-uniform and unsteady current
    (Eq. 2, Eq. 3)"). By default it does not: the relative dynamics stay those of calm
    water and the current enters the kinematics only, as for the slowly varying current
    of `remus_jax.GaussMarkov` in Monte Carlo, whose stored results depend on it
    (docs/montecarlo.md says when neglecting the term is fair). The switch lives on the
    path, not on the functions that integrate it, so every analysis that takes a path
    takes the choice with it.
    """

    t0: Any
    dt: Any
    cx: Any
    cy: Any
    eq2: bool = eqx.field(static=True, default=False)

    @property
    def eq2_terms(self) -> bool:
        """`eq2`: the path's Eq. 2 term only when asked for (the class docstring)."""
        return bool(self.eq2)

    def _interval(self, t):
        """The lower node's index and the weight of the upper node at `t`."""
        n = self.cx.shape[-1]
        s = jnp.clip((t - self.t0) / self.dt, 0.0, n - 1.0)
        i = jnp.clip(jnp.floor(s), 0, n - 2).astype(jnp.int32)
        return i, s - i

    def _take(self, a, i):
        """Component `a`'s node values at the indices `i` and `i + 1`."""
        if a.ndim == 1:
            return a[i], a[i + 1]
        ib = jnp.broadcast_to(i, a.shape[:-1])[..., None]
        at = lambda j: jnp.take_along_axis(a, j, axis=-1)[..., 0]  # noqa: E731
        return at(ib), at(ib + 1)

    def velocity_at(self, t):
        """(cx, cy) at time `t`: a scalar time for every path, or one time per path (the
        per-trajectory times of the lanes integrator)."""
        i, w = self._interval(t)

        def take(a):
            lo, hi = self._take(a, i)
            return lo * (1.0 - w) + hi * w

        return take(self.cx), take(self.cy)

    def time_derivative(self, t, position):
        """Exact: the slope of the interval holding `t` (the later one at a node), zero
        outside the grid (the velocity is held there). `t` a scalar or one time per path.

        **Arguments:** `t` a time (s); `position` (..., k).

        **Returns:** an array (..., k)."""
        n = self.cx.shape[-1]
        i, _ = self._interval(t)
        inside = (t >= self.t0) & (t < self.t0 + (n - 1) * self.dt)

        def slope(a):
            lo, hi = self._take(a, i)
            return jnp.where(inside, (hi - lo) / self.dt, 0.0)

        return stack_horizontal(slope(self.cx), slope(self.cy), as_position(position))

    def earth_velocity(self, t, position):
        """`velocity_at(t)` at every position, as an array of the position's shape (zero
        down component for a 3-D position)."""
        return _uniform_velocity(self.velocity_at(t), t, position)

    def batch_axes(self):
        axis = 0 if jnp.ndim(self.cx) >= 2 else None
        return jax.tree.map(lambda _: None, self) if axis is None else _axes_path(self, axis)

    def displacement(self, t_a, t_b):
        """Exact for the piecewise-linear velocity: the trapezoid rule node to node, and the
        quadratic within the interval of each end (held constant outside the grid)."""
        return self._integral(self.cx, t_b) - self._integral(self.cx, t_a), \
            self._integral(self.cy, t_b) - self._integral(self.cy, t_a)

    def _integral(self, a, t):
        # F(t) = the integral of the interpolated component from t0 to t; `t` has the
        # path's batch shape, optionally followed by more axes.
        n = a.shape[-1]
        dt = self.dt
        cum = jnp.concatenate([jnp.zeros(a.shape[:-1] + (1,), a.dtype),
                               jnp.cumsum(0.5 * (a[..., 1:] + a[..., :-1]) * dt, axis=-1)], axis=-1)
        lead = a.shape[:-1]
        t = jnp.asarray(t)
        if t.ndim < len(lead):  # one time for every path
            t = jnp.broadcast_to(t, lead)
        s = (t - self.t0) / dt
        before = jnp.minimum(s, 0.0) * dt  # held at the first value before the grid
        after = jnp.maximum(s - (n - 1.0), 0.0) * dt  # and at the last after it
        sc = jnp.clip(s, 0.0, n - 1.0)
        i = jnp.clip(jnp.floor(sc), 0, n - 2).astype(jnp.int32)
        w = (sc - i) * dt

        def at(x, j):
            if not lead:
                return x[j]
            j = jnp.broadcast_to(j, lead + j.shape[len(lead):]) if j.ndim >= len(lead) else jnp.broadcast_to(j, lead)
            flat = j.reshape(lead + (-1,))
            return jnp.take_along_axis(x, flat, axis=-1).reshape(j.shape)

        a_i, a_j = at(a, i), at(a, i + 1)
        inside = at(cum, i) + a_i * w + (a_j - a_i) * w**2 / (2.0 * dt)
        return inside + _trailing(a[..., 0], t) * before + _trailing(a[..., -1], t) * after

    def step_ts(self):
        # The interpolated velocity has kinks at the nodes: stepped across, each costs
        # accuracy (about 1e-5 m in 60 s at rtol 1e-8, against 1e-7 stepping onto them).
        return self.t0 + self.dt * jnp.arange(self.cx.shape[-1], dtype=jnp.result_type(self.dt))


def as_current(current) -> AbstractCurrent:
    """`None` is calm water; any `AbstractCurrent` is returned as it is (docs/currents.md,
    "What the vector field takes today"). A sum that mixes a `CurrentPath` without its
    Eq. 2 term (`eq2=False`) with a current whose Eq. 2 terms enter the dynamics is refused:
    the sum's acceleration would silently include the path's (build the path with
    `eq2=True`). Anything else is a ParameterError naming `current`."""
    from ._errors import ParameterError

    if current is None:
        return CalmWater()
    if not isinstance(current, AbstractCurrent):
        raise ParameterError("current", "must be a current (remus_jax.Current, CurrentPath, a current of "
                             "remus_jax.currents) or None", type(current).__name__)
    if current.eq2_terms and _plain_paths(current):
        raise ParameterError("current", "a sum of currents with Eq. 2 terms must not hold a CurrentPath without "
                             "them: build the path with eq2=True (docs/theory.md, \"Non-uniform and unsteady "
                             "current (Eq. 2, Eq. 3)\")", type(current).__name__)
    return current


def as_one_current(current, what: str) -> AbstractCurrent:
    """`as_current`, refusing a batch of currents (leaves with one value per trajectory,
    `AbstractCurrent.batch_axes`): `what` (a portrait, a manoeuvre) takes one current
    for every item. A ParameterError naming `current`."""
    from ._errors import ParameterError

    current = as_current(current)
    if any(a is not None for a in jax.tree.leaves(current.batch_axes(), is_leaf=lambda a: a is None)):
        raise ParameterError("current", f"{what} takes one current for every item, not a batch of currents",
                             type(current).__name__)
    return current


def _plain_paths(current) -> bool:
    """Whether `current` is a sum holding a `CurrentPath` with `eq2=False`."""
    terms = getattr(current, "terms", None)
    if terms is None:
        return False
    return any((isinstance(c, CurrentPath) and not c.eq2) or _plain_paths(c) for c in terms)


def _require_uniform(current, what: str) -> None:
    """A ParameterError naming `current` when it varies in space (it has no `what`)."""
    if not current.uniform:
        from ._errors import ParameterError

        raise ParameterError("current", f"{type(current).__name__} varies in space: it has no {what}; "
                             "use earth_velocity(t, position)", type(current).__name__)


def as_position(position):
    """`position` as an array (..., k) of earth-frame positions, k = 2 (x_N, y_E) or 3
    (x_N, y_E, z_D); else a ParameterError naming `position`."""
    position = jnp.asarray(position)
    if position.ndim == 0 or position.shape[-1] not in (2, 3):
        from ._errors import ParameterError

        raise ParameterError("position", "must have 2 (x_N, y_E) or 3 (x_N, y_E, z_D) components on its last axis",
                             tuple(position.shape))
    return position


def _uniform_velocity(c, t, position):
    """The earth-frame velocity `c = (cx, cy)` of a uniform current as an array of the
    shape of `position` (..., 2) or (..., 3), with a zero down component."""
    return stack_horizontal(c[0], c[1], as_position(position))


def stack_horizontal(cn, ce, position):
    """A horizontal velocity (north `cn`, east `ce`) as an array (..., k) like `position`
    (k = 3: a zero down component), broadcast against the position's leading axes."""
    k = position.shape[-1]
    shape = jnp.broadcast_shapes(jnp.shape(cn), jnp.shape(ce), position.shape[:-1])
    parts = [cn, ce] + ([jnp.zeros((), jnp.result_type(cn, ce))] if k == 3 else [])
    return jnp.stack([jnp.broadcast_to(p, shape) for p in parts], axis=-1)


def _pointwise(f, out: str):
    """`f(t, x)` of one time and one point (x of k components) broadcast over leading
    axes of `t` and `position` (`jnp.vectorize` with signature `(),(k)->out`)."""
    return jnp.vectorize(f, signature=f"(),(k)->{out}")


def _trailing(a, t):
    """`a` with trailing axes added to match the extra trailing axes of `t`."""
    a = jnp.asarray(a)
    extra = jnp.ndim(t) - a.ndim
    return a.reshape(a.shape + (1,) * extra) if extra > 0 else a


def _axes_path(path, axis):
    # A CurrentPath of per-trajectory velocities: t0 and dt shared, cx and cy mapped.
    return eqx.tree_at(lambda p: (p.t0, p.dt, p.cx, p.cy), path, (None, None, axis, axis),
                       is_leaf=lambda x: x is None)


class Current3D(eqx.Module):
    """A steady, spatially uniform, irrotational current in 3-D, for the 6-DOF model
    (docs/sixdof.md, "Current in 3-D"): V_c = Uc (cos a cos b, cos a sin b, sin a) in the
    earth frame (north, east, down).

    **Arguments:** `speed` Uc (m/s, >= 0); `direction` b (rad), the horizontal direction
    the water flows towards, measured like the heading psi; `vertical_angle` a (rad, in
    [-pi/2, pi/2]; default 0, a horizontal current), positive when the water flows
    downward. `Current3D.from_degrees` takes the angles in degrees. Not a horizontal
    current: the 3-DOF functions refuse it (a plain `Current` is the 6-DOF model's
    horizontal current too).
    """

    speed: Any = float_field("current.speed", "must be >= 0 (m/s)", lambda v: v >= 0)
    direction: Any = float_field("current.direction", "must be finite")
    vertical_angle: Any = float_field("current.vertical_angle", "must be in [-pi/2, pi/2] (rad)",
                                      lambda v: np.abs(v) <= np.pi / 2, default=0.0)

    def __check_init__(self):
        require_float64("a Current3D")
        from ._validate import check_fields

        check_fields(self)
        speed = concrete(self.speed)
        if speed is not None and np.any(speed > PLAUSIBLE_CURRENT):
            from ._errors import physics_warning

            physics_warning(f"current.speed = {show(speed)} m/s: faster than any ocean current (the strongest, in "
                            f"tidal races, reach about {PLAUSIBLE_CURRENT:g} m/s); computing on")

    def __repr__(self):
        return module_repr(self)

    @classmethod
    def from_degrees(cls, speed, direction_deg, vertical_angle_deg=0.0) -> "Current3D":
        """A current of `speed` m/s flowing towards `direction_deg` degrees, `vertical_angle_deg`
        degrees below the horizontal."""
        require_float64("a Current3D")
        return cls(speed=speed, direction=jnp.deg2rad(float_array(direction_deg, "direction_deg")),
                   vertical_angle=jnp.deg2rad(float_array(vertical_angle_deg, "vertical_angle_deg")))

    def velocity3(self):
        """Earth-frame velocity (V_N, V_E, V_D) (m/s)."""
        horizontal = self.speed * jnp.cos(self.vertical_angle)
        return (horizontal * jnp.cos(self.direction), horizontal * jnp.sin(self.direction),
                self.speed * jnp.sin(self.vertical_angle))


def as_current3(current):
    """The current of the 6-DOF model: None (calm water), a `CalmWater`, one steady
    `Current` (horizontal) or one `Current3D`; anything else (a `CurrentPath`, a batch of
    currents) a ParameterError naming `current`."""
    from ._errors import ParameterError

    if current is None:
        return CalmWater()
    if not isinstance(current, (CalmWater, Current, Current3D)):
        raise ParameterError("current", "must be None, a steady remus_jax.Current or a remus_jax.sixdof.Current3D "
                             "(the 6-DOF model takes steady uniform currents)", type(current).__name__)
    from ._validate import check_float64_leaves

    check_float64_leaves(current, "current")
    if any(jnp.ndim(leaf) != 0 for leaf in jax.tree.leaves(current)):
        raise ParameterError("current", "must be one current, not a batch",
                             [tuple(jnp.shape(leaf)) for leaf in jax.tree.leaves(current)])
    return current


def earth_velocity3(current, t=None):
    """Earth-frame current velocity (V_N, V_E, V_D) of a `Current3D`, or of a horizontal
    current (an `AbstractCurrent`, V_D = 0)."""
    if isinstance(current, Current3D):
        return current.velocity3()
    cx, cy = current.velocity_at(t)
    return cx, cy, jnp.zeros_like(cx)
