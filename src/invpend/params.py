"""Rig parameters: the :class:`Plant` and its TOML plant files.

A plant file is the only place a physical number lives. It is read by
:func:`load_plant`, every value is checked (type, finite, sign), and the
result is a frozen :class:`Plant` in SI units. A bad file raises
:class:`PlantError` whose message is one line naming the file, the field
and what is wrong.

File format (``models/plants/<name>.toml``)::

    name = "Quanser IP01, long pendulum"
    source = "where every number comes from"
    gravity = 9.8                 # m/s²
    [cart]
    mass = 0.45                   # kg, without reflected rotor inertia
    viscous_friction = 0.0        # N·s/m
    coulomb_friction = 0.0        # N, dry friction on the track (optional, default 0)
    travel = 0.914                # m between end stops, centred on x = 0
    [pendulum]
    mass = 0.21                   # kg
    com_distance = 0.305          # m, pivot to centre of mass
    inertia = 0.00651             # kg·m² about the centre of mass (optional)
    viscous_friction = 0.0        # N·m·s/rad at the pivot
    coulomb_friction = 0.0        # N·m at the pivot (optional, default 0)
    [motor]                       # DC motor, gearbox, pinion and rack; u is voltage
    torque_constant = 0.00767     # N·m/A
    back_emf_constant = 0.00767   # V·s/rad
    resistance = 2.6              # Ω
    inductance = 0.0              # H; > 0 adds the current as a fifth state
    rotor_inertia = 3.87e-7       # kg·m²
    gear_ratio = 3.7              # motor turns per pinion turn
    pinion_radius = 0.00635       # m
    voltage_limit = 6.0           # V
    viscous_friction = 0.0        # N·m·s/rad at the motor shaft (optional, default 0)
    coulomb_friction = 0.0        # N·m at the motor shaft (optional, default 0)

The motor's frictions reach the cart through the gear and pinion: the
viscous one as ``viscous_friction·(Kg/r)²`` [N·s/m], the Coulomb one as
``coulomb_friction·Kg/r`` [N], added to the cart's own. Coulomb (dry)
friction is MuJoCo's joint ``frictionloss``; see :mod:`invpend.model` for
the law both models follow.

Instead of ``[motor]`` a plant may have ``[force]`` (``gain`` [N per unit
of u], ``command_limit`` [units of u]): the input u, at most
``command_limit`` in magnitude, then acts on the cart as a force ``gain·u``.
The limit is on the command, as a voltage limit is on a motor: a plant with
less gain (a worn drive, a sweep's sample) has less force, not a wider
command range.

An optional ``[uncertainty]`` table says which fields are uncertain and
over what range; its keys are dotted fields (quoted, or as dotted keys),
its values uniform ranges in the syntax of ``invpend sweep --vary``
(``a..b`` absolute, ``0.8x..1.2x`` relative to the value in the file)::

    [uncertainty]
    "pendulum.mass" = "0.95x..1.15x"
    "cart.viscous_friction" = "0..5"   # N·s/m

Each range is turned into SI units when the file loads and kept on the
plant as :attr:`Plant.uncertainty` (:class:`UncertainRange`); it does not
change the plant's own values. Further, named sets may follow, each the
``[uncertainty]`` table with some ranges replaced or added (a campaign's
stressed set, say; :func:`uncertainty_set` gives the plant with one)::

    [uncertainty_sets.worn_drive]
    "force.gain" = "0.15x..1.2x"

The rest of the file's values stay as they are. :func:`with_uncertainty` replaces or adds
ranges (``FIELD=RANGE``, the ``--uncertain`` option); see
:mod:`invpend.uncertainty` for the models built from them.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
import unicodedata
from dataclasses import dataclass
from pathlib import Path

from invpend.errors import InvpendError
from invpend.paths import plants_dir

__all__ = [
    "Cart",
    "FieldSpec",
    "ForceDrive",
    "Motor",
    "Pendulum",
    "Plant",
    "PlantError",
    "UncertainRange",
    "field_names",
    "field_spec",
    "load_plant",
    "physical_refusal",
    "plant_names",
    "plant_reason",
    "uniform_range",
    "uncertainty_set",
    "with_uncertainty",
]


class PlantError(InvpendError):
    """A plant file (or a change to a plant) that cannot be used."""


@dataclass(frozen=True)
class Cart:
    """The cart on its track.

    Attributes:
        mass: cart mass [kg], without the motor's reflected rotor inertia.
        viscous_friction: viscous friction on the track [N·s/m].
        travel: distance between the end stops [m], centred on x = 0.
        coulomb_friction: dry friction on the track, the largest force it holds [N].
    """

    mass: float
    viscous_friction: float
    travel: float
    coulomb_friction: float = 0.0


@dataclass(frozen=True)
class Pendulum:
    """The pendulum on its pivot.

    Attributes:
        mass: pendulum mass [kg].
        com_distance: pivot to centre of mass [m].
        inertia: moment of inertia about the centre of mass, about the
            pivot axis [kg·m²].
        viscous_friction: viscous friction at the pivot [N·m·s/rad].
        coulomb_friction: dry friction at the pivot, the largest torque it holds [N·m].
        inertia_given: False when the file left the inertia out: it is then the uniform rod's, m·(2l)²/12, and
            follows a changed mass or com_distance (``--set``, a sweep's samples) as the file's rod would.
    """

    mass: float
    com_distance: float
    inertia: float
    viscous_friction: float
    coulomb_friction: float = 0.0
    inertia_given: bool = dataclasses.field(default=True, compare=False)


@dataclass(frozen=True)
class Motor:
    """A DC motor driving the cart through a gearbox, a pinion and a rack.

    The motor shaft turns ``gear_ratio / pinion_radius`` radians per metre
    of cart travel (:attr:`transmission`), so its torque reaches the cart
    multiplied by that factor and its rotor inertia appears as an added
    cart mass ``rotor_inertia · transmission²``.

    Attributes:
        torque_constant: Kt [N·m/A].
        back_emf_constant: Ke [V·s/rad].
        resistance: armature resistance R [Ω].
        inductance: armature inductance L [H]; 0 makes the current
            algebraic, > 0 makes it a fifth state.
        rotor_inertia: Jm, rotor inertia at the motor shaft [kg·m²].
        gear_ratio: Kg, motor turns per pinion turn [-].
        pinion_radius: r [m].
        voltage_limit: largest terminal voltage magnitude [V].
        viscous_friction: viscous friction at the motor shaft [N·m·s/rad].
        coulomb_friction: dry friction at the motor shaft [N·m].
    """

    torque_constant: float
    back_emf_constant: float
    resistance: float
    inductance: float
    rotor_inertia: float
    gear_ratio: float
    pinion_radius: float
    voltage_limit: float
    viscous_friction: float = 0.0
    coulomb_friction: float = 0.0

    @property
    def transmission(self) -> float:
        """Motor shaft angle per cart displacement, Kg/r [rad/m]."""
        return self.gear_ratio / self.pinion_radius

    @property
    def reflected_mass(self) -> float:
        """Rotor inertia as seen by the cart, Jm·(Kg/r)² [kg]."""
        return self.rotor_inertia * self.transmission**2


@dataclass(frozen=True)
class ForceDrive:
    """An ideal force actuator on the cart: F = gain·u.

    Attributes:
        gain: force per unit of input [N/unit].
        command_limit: largest |u| the drive accepts [units of u]; the largest force is ``gain·command_limit``.
    """

    gain: float
    command_limit: float


@dataclass(frozen=True)
class Plant:
    """One rig: cart, pendulum and either a DC motor or a force drive.

    Conventions: state ``[x, θ, ẋ, θ̇]`` (plus the motor current ``i`` [A]
    when the motor has inductance); x [m] positive to the right, θ [rad]
    from upright, positive when the top moves toward +x.

    Attributes:
        name: human-readable name of the rig.
        source: where the numbers come from.
        gravity: g [m/s²].
        cart, pendulum: the two bodies.
        motor: the DC motor, or None for a force-driven plant.
        force: the force drive, or None for a motor-driven plant.
        path: the file it was loaded from, if any.
        uncertainty: the uncertain fields and their ranges, in SI units
            (the ``[uncertainty]`` table, in the file's order); empty when
            nothing is declared uncertain. Not part of the plant's values:
            it leaves the physics, equality and :meth:`with_values` alone
            (the ranges are kept as they are, in absolute units).
        uncertainty_sets: the named sets of ``[uncertainty_sets.NAME]`` tables, in the file's order:
            ``(name, ranges)``, the ranges that replace or add to :attr:`uncertainty` in that set
            (:func:`uncertainty_set`).
    """

    name: str
    source: str
    gravity: float
    cart: Cart
    pendulum: Pendulum
    motor: Motor | None = None
    force: ForceDrive | None = None
    path: Path | None = dataclasses.field(default=None, compare=False)
    uncertainty: tuple[UncertainRange, ...] = dataclasses.field(default=(), compare=False)
    uncertainty_sets: tuple[tuple[str, tuple[UncertainRange, ...]], ...] = dataclasses.field(default=(), compare=False)

    def __post_init__(self) -> None:
        if (self.motor is None) == (self.force is None):
            raise PlantError(f"{self._where()}: needs exactly one of [motor] or [force]")

    def _where(self) -> str:
        return str(self.path) if self.path else f"plant {self.name!r}"

    @property
    def input_limit(self) -> float:
        """Largest |u| the drive accepts [V for a motor, units of u for a force drive]."""
        if self.motor is not None:
            return self.motor.voltage_limit
        return self.force.command_limit

    @property
    def largest_force(self) -> float:
        """The largest force the drive holds on a standing cart [N]: a motor's stall force at its voltage limit
        (Kt·(Kg/r)·V/R), a force drive's gain·command_limit."""
        if self.motor is not None:
            mot = self.motor
            return mot.torque_constant * mot.transmission * mot.voltage_limit / mot.resistance
        return self.force.gain * self.force.command_limit

    @property
    def input_unit(self) -> str:
        """The unit of u: "V" for a motor, "" for a force drive's command."""
        return "V" if self.motor is not None else ""

    @property
    def input_name(self) -> str:
        """What u is: "voltage [V]" or "force command [N/gain]"."""
        return "voltage [V]" if self.motor is not None else "force command [-]"

    @property
    def has_current_state(self) -> bool:
        """True when the motor inductance makes the current a fifth state."""
        return self.motor is not None and self.motor.inductance > 0

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the state entries, in order."""
        base = ("x", "theta", "x_dot", "theta_dot")
        return base + ("current",) if self.has_current_state else base

    @property
    def cart_mass_total(self) -> float:
        """Cart mass plus the motor's reflected rotor inertia [kg]."""
        extra = self.motor.reflected_mass if self.motor is not None else 0.0
        return self.cart.mass + extra

    @property
    def cart_viscous_total(self) -> float:
        """Viscous friction on the cart plus the motor shaft's, reflected: ``c + B_m·(Kg/r)²`` [N·s/m]."""
        extra = self.motor.viscous_friction * self.motor.transmission**2 if self.motor is not None else 0.0
        return self.cart.viscous_friction + extra

    @property
    def uncertainty_box(self) -> tuple[tuple[str, float, float], ...]:
        """The uncertain ranges as plain data, ``((field, low, high), ...)``: a Plant's equality and hash leave
        :attr:`uncertainty` out, so a cache keyed on a plant adds this."""
        return tuple((u.field, u.low, u.high) for u in self.uncertainty)

    @property
    def coulomb_limits(self) -> tuple[float, float]:
        """Dry friction's limits on the cart and the pendulum: ``(F_c + τ_m·Kg/r, τ_p)`` [N, N·m]."""
        extra = self.motor.coulomb_friction * self.motor.transmission if self.motor is not None else 0.0
        return self.cart.coulomb_friction + extra, self.pendulum.coulomb_friction

    def value(self, dotted: str) -> float:
        """A field by its dotted name, e.g. ``"pendulum.mass"``."""
        section, _, field = dotted.rpartition(".")
        part = getattr(self, section, None) if section else self
        if part is None or field not in _SCHEMA.get(section, {}) or not hasattr(part, field):
            raise PlantError(f"{self._where()}: no field {dotted!r}")
        return float(getattr(part, field))

    def with_values(self, changes: dict[str, float]) -> Plant:
        """A copy with dotted fields changed, e.g. ``{"pendulum.mass": 0.3}``.

        The result is checked like a plant file; ``motor.*`` fields need a
        motor plant and ``force.*`` a force plant.
        """
        raw = _to_raw(self)
        for dotted, value in changes.items():
            section, _, field = dotted.rpartition(".")
            table = raw.get(section) if section else raw
            if not isinstance(table, dict) or field not in _SCHEMA[section]:
                raise PlantError(f"{self._where()}: no field {dotted!r} to change")
            table[field] = value
        changed = ", ".join(f"{k} = {v:g}" if isinstance(v, (int, float)) else f"{k} = {v!r}" for k, v in changes.items())
        plant = _from_raw(raw, self.path, where=f"{self._where()} with {changed}" if changes else None)
        if not self.uncertainty and not self.uncertainty_sets:
            return plant
        return dataclasses.replace(plant, uncertainty=_followed(self.uncertainty, plant, changes, "uncertainty"),
                                   uncertainty_sets=tuple((name, _followed(ranges, plant, changes, f"uncertainty_sets.{name}"))
                                                          for name, ranges in self.uncertainty_sets))

    def without_uncertain(self, dotted: str) -> Plant:
        """A copy with ``dotted`` no longer uncertain (in :attr:`uncertainty` and every set)."""
        def kept(ranges):
            return tuple(r for r in ranges if r.field != dotted)

        return dataclasses.replace(self, uncertainty=kept(self.uncertainty),
                                   uncertainty_sets=tuple((name, kept(r)) for name, r in self.uncertainty_sets))

    def to_toml(self) -> str:
        """The plant as a plant file's text (every field in SI units, its [uncertainty] ranges as given):
        ``load_plant`` of that file gives this plant back, e.g. for a rig of :func:`invpend.rigs.random_rig`."""
        raw = _to_raw(self)
        lines = [f"name = {json.dumps(self.name, ensure_ascii=False)}",
                 f"source = {json.dumps(self.source, ensure_ascii=False)}", f"gravity = {self.gravity!r}"]
        for section, table in raw.items():
            if isinstance(table, dict):
                lines += ["", f"[{section}]"] + [f"{key} = {float(value)!r}" + (f"  # {unit}" if (
                    unit := _SCHEMA[section][key].unit) else "") for key, value in table.items()]
        for header, ranges in [("uncertainty", self.uncertainty)] + [(f"uncertainty_sets.{name}", ranges)
                                                                   for name, ranges in self.uncertainty_sets]:
            if ranges:
                lines += ["", f"[{header}]"] + [f'"{r.field}" = "{r.relative or f"{r.low!r}..{r.high!r}"}"'
                                                for r in ranges]
        return "\n".join(lines) + "\n"

    def uncertain(self, dotted: str) -> UncertainRange | None:
        """The range of an uncertain field, or None when the field is not declared uncertain."""
        return next((r for r in self.uncertainty if r.field == dotted), None)


@dataclass(frozen=True)
class UncertainRange:
    """One uncertain plant field: its true value lies somewhere in ``[low, high]``.

    Attributes:
        field: dotted plant field, e.g. ``"pendulum.mass"``.
        low, high: the ends of the range, ``low < high``, in the field's SI
            unit (:func:`field_spec`, e.g. kg for ``pendulum.mass``); a
            relative range (``0.8x..1.2x``) gives the absolute values
            against the field's nominal value.
        relative: the range as written when an end is relative (``"0.8x..1.2x"``), else "": such a range
            follows its field's nominal when :meth:`Plant.with_values` (``--set``) changes it.
    """

    field: str
    low: float
    high: float
    relative: str = ""

    @property
    def unit(self) -> str:
        """The field's SI unit ("" for a dimensionless one)."""
        return field_spec(self.field).unit


@dataclass(frozen=True)
class FieldSpec:
    """One numeric field of a plant file: its unit and its plausible physical range.

    A value is accepted when ``low <= value <= high`` (``low < value`` with
    ``low_open``). The ranges are wide — they hold every rig from a desk toy
    to a lab crane — and exist to refuse typing mistakes and absurd values
    (a mass of 1e300 kg) with a message, before MuJoCo or the solvers fail
    on them.
    """

    unit: str
    low: float
    high: float
    low_open: bool = False
    required: bool = True

    def text(self) -> str:
        """The range as text, e.g. ``(0, 1000] kg``."""
        unit = f" {self.unit}" if self.unit else ""
        return f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}]{unit}"

    def accepts(self, value: float) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        return above and value <= self.high


# section -> field -> spec; "" is the top level.
_SCHEMA: dict[str, dict[str, FieldSpec]] = {
    "": {"gravity": FieldSpec("m/s²", 0.1, 100.0)},
    "cart": {
        "mass": FieldSpec("kg", 1e-3, 1e4),
        "viscous_friction": FieldSpec("N·s/m", 0.0, 1e4),
        "travel": FieldSpec("m", 0.01, 100.0),
        "coulomb_friction": FieldSpec("N", 0.0, 1e5, required=False),
    },
    "pendulum": {
        "mass": FieldSpec("kg", 1e-4, 1e4),
        # 0: balanced on its pivot (the centre of mass on the axis; needs an explicit inertia).
        "com_distance": FieldSpec("m", 0.0, 10.0),
        "inertia": FieldSpec("kg·m²", 1e-10, 1e4, required=False),
        "viscous_friction": FieldSpec("N·m·s/rad", 0.0, 1e3),
        "coulomb_friction": FieldSpec("N·m", 0.0, 1e4, required=False),
    },
    "motor": {
        "torque_constant": FieldSpec("N·m/A", 1e-6, 100.0),
        "back_emf_constant": FieldSpec("V·s/rad", 1e-6, 100.0),
        "resistance": FieldSpec("Ω", 1e-4, 1e5),
        "inductance": FieldSpec("H", 0.0, 10.0),
        "rotor_inertia": FieldSpec("kg·m²", 0.0, 10.0),
        "gear_ratio": FieldSpec("", 1e-3, 1e4),
        "pinion_radius": FieldSpec("m", 1e-4, 1.0),
        "voltage_limit": FieldSpec("V", 0.0, 1e5, low_open=True),
        "viscous_friction": FieldSpec("N·m·s/rad", 0.0, 100.0, required=False),
        "coulomb_friction": FieldSpec("N·m", 0.0, 100.0, required=False),
    },
    "force": {"gain": FieldSpec("N per unit of u", 0.0, 1e7, low_open=True),
              "command_limit": FieldSpec("units of u", 0.0, 1e7, low_open=True)},
}
_TEXT_FIELDS = ("name", "source")


def field_spec(dotted: str) -> FieldSpec:
    """The unit and range of a dotted plant field, e.g. ``"pendulum.mass"``."""
    section, _, field = dotted.rpartition(".")
    try:
        return _SCHEMA[section][field]
    except KeyError:
        raise PlantError(f"no plant field {dotted!r}") from None


def field_names() -> list[str]:
    """Every numeric plant field, dotted."""
    return [f"{section}.{field}" if section else field for section, fields in _SCHEMA.items() for field in fields]


NUMBER_PATTERN = r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
"""A number as the options and data files write it (regular expression): ASCII digits, a point, an exponent."""

_NUMBER_TEXT = re.compile(rf"\s*(?:{NUMBER_PATTERN}|[-+]?(?:inf|infinity|nan))\s*", re.IGNORECASE)


def parse_number(text: str) -> float:
    """``text`` (a CSV cell, an option's value) as a float, written as :data:`NUMBER_PATTERN` or inf/nan (for
    the caller to refuse as not finite). This is the one reader of a number given as text.

    Raises:
        ValueError: anything else; Python's ``float`` alone would also read ``1_000`` as 1000 and digits of
            other scripts, which no data file or option means.
    """
    if not _NUMBER_TEXT.fullmatch(text):
        raise ValueError(f"not a number: {text!r}")
    return float(text)

_UNIFORM = re.compile(rf"({NUMBER_PATTERN})(x?)\.\.({NUMBER_PATTERN})(x?)")


def uniform_range(spec: str, field: str, nominal: float) -> tuple[float, float] | None:
    """A uniform range as absolute ``(low, high)``, or None when ``spec`` has another form.

    ``a..b`` is absolute; an end with ``x`` (``0.8x..1.2x``) is relative to
    ``nominal``, the field's value. This is the one parser of the range
    syntax: ``invpend sweep --vary``, the ``[uncertainty]`` table and
    ``--uncertain`` all read it here. ``spec`` must have no blanks.

    Raises:
        ValueError: with the reason (one line, without the field's or the
            option's name in front): a relative range about a nominal of 0,
            or a range that does not run from low to high.
    """
    if "..." in spec:  # 0.5x...2x would read as 0.5x to .2x
        raise ValueError("write a range with two dots, a..b or 0.8x..1.2x")
    m = _UNIFORM.fullmatch(spec)
    if not m:
        return None
    lo, rel_lo, hi, rel_hi = float(m[1]), m[2], float(m[3]), m[4]
    if (rel_lo or rel_hi) and nominal == 0:
        raise ValueError(f"the nominal {field} is 0, so a relative range is empty; give an absolute one, e.g. 0.1..0.3")
    lo, hi = lo * nominal if rel_lo else lo, hi * nominal if rel_hi else hi
    if not lo < hi:
        raise ValueError("the range must run from low to high")
    return lo, hi


def plant_reason(exc: PlantError, plant: Plant) -> str:
    """A plant error's text without the plant file in front (the file is not at fault, the value is)."""
    text = str(exc)
    where = plant._where()
    if where and text.startswith(where):
        text = text[len(where):]
        if text.startswith(" with "):  # "FILE with field = value: field: what"
            text = text.partition(": ")[2]
        text = text.removeprefix(": ")
    return text


def physical_refusal(plant: Plant, field: str, value: float) -> str | None:
    """Why ``plant`` would refuse ``value`` for ``field`` (its physical range), or None when it accepts it."""
    try:
        plant.with_values({field: value})
    except PlantError as exc:
        return plant_reason(exc, plant)
    return None


def _fields_of(plant: Plant) -> list[str]:
    """The dotted numeric fields this plant has (a motor plant has no force.*, and the other way round)."""
    return [f for f in field_names() if not f.rpartition(".")[0] or getattr(plant, f.rpartition(".")[0]) is not None]


def _uncertain_range(plant: Plant, field: str, spec: str, label: str) -> UncertainRange:
    """``spec`` (no blanks) as the range of ``field`` on ``plant``; ``label`` leads every refusal."""
    try:
        nominal = plant.value(field)
    except PlantError:
        raise PlantError(f"{label}: unknown field {field!r} (expected one of {', '.join(_fields_of(plant))})") from None
    try:
        bounds = uniform_range(spec, field, nominal)
    except ValueError as exc:
        raise PlantError(f"{label}: {exc}") from None
    if bounds is None:
        unit = field_spec(field).unit
        raise PlantError(f"{label}: expected a uniform range a..b (absolute) or 0.8x..1.2x (relative to the nominal "
                         f"{nominal:g}{' ' + unit if unit else ''})")
    for what, value in zip(("the low end", "the high end"), bounds):
        reason = physical_refusal(plant, field, value)
        if reason:
            raise PlantError(f"{label}: {what} {value:g} is outside the physical range ({reason})")
    if field == "motor.inductance" and not (nominal > 0 and bounds[0] > 0):
        raise PlantError(f"{label}: the current is a state only when motor.inductance > 0, so this range mixes "
                         "4- and 5-state models; give a range above 0 on a plant with inductance")
    return UncertainRange(field, *bounds, relative=spec if "x" in spec else "")


def _followed(ranges: tuple[UncertainRange, ...], plant: Plant, changes: dict, table: str) -> tuple[UncertainRange, ...]:
    """The ranges on ``plant``, whose ``changes`` moved some nominals: a relative range of a changed field is
    taken again about its new value (and checked again; about a value of 0 it is empty, and left out, as the
    field is then certain); the rest stay as they are."""
    return tuple(_uncertain_range(plant, r.field, r.relative, f'{plant._where()}: {table}."{r.field}" = '
                                  f'"{r.relative}" about the changed value')
                 if r.relative and r.field in changes else r for r in ranges
                 if not (r.relative and r.field in changes and plant.value(r.field) == 0))


def _uncertainty_table(where: str, table: object, plant: Plant, name: str = "uncertainty") -> tuple[UncertainRange, ...]:
    """The ``[uncertainty]`` table (or another, ``name``), checked against ``plant`` (its nominal values and
    physical ranges)."""
    if not isinstance(table, dict):
        raise PlantError(f'{where}: [{name}] must be a table of "FIELD" = "RANGE", e.g. "pendulum.mass" = "0.8x..1.2x"')
    flat: list[tuple[str, object]] = []
    for key, value in table.items():
        if isinstance(value, dict):  # a dotted key without quotes (pendulum.mass = ...) or [uncertainty.pendulum]
            flat += [(f"{key}.{sub}", v) for sub, v in value.items()]
        else:
            flat.append((key, value))
    ranges: dict[str, UncertainRange] = {}
    for key, value in flat:
        field = key.strip()
        label = f'{where}: {name}."{field}"'
        if field in ranges:
            raise PlantError(f"{label}: given twice; give each field once")
        if not isinstance(value, str):
            raise PlantError(f'{label}: must be a range string such as "0.8x..1.2x" or "0.1..0.3", got {value!r}')
        ranges[field] = _uncertain_range(plant, field, value.replace(" ", ""), f'{label} = "{value}"')
    return tuple(ranges.values())


def _uncertainty_sets(where: str, tables: object, plant: Plant) -> tuple[tuple[str, tuple[UncertainRange, ...]], ...]:
    """The ``[uncertainty_sets.NAME]`` tables, each checked like ``[uncertainty]``."""
    if not isinstance(tables, dict) or not all(isinstance(t, dict) for t in tables.values()):
        raise PlantError(f'{where}: uncertainty_sets must hold named tables, e.g. [uncertainty_sets.worn_drive] '
                         f'with "force.gain" = "0.15x..1.2x"')
    return tuple((name, _uncertainty_table(where, table, plant, f"uncertainty_sets.{name}"))
                 for name, table in tables.items())


def uncertainty_set(plant: Plant, name: str) -> Plant:
    """The plant with its named uncertainty set (``[uncertainty_sets.NAME]``): its uncertainty with the set's
    ranges replacing or added to the fields they name.

    Raises:
        PlantError: the plant has no set of that name (the message lists those it has).
    """
    sets = dict(plant.uncertainty_sets)
    if name not in sets:
        have = ", ".join(sets) or "none"
        raise PlantError(f"{plant.name}: no uncertainty set {name!r} ([uncertainty_sets.{name}]); it has: {have}")
    ranges = {r.field: r for r in plant.uncertainty}
    ranges.update((r.field, r) for r in sets[name])
    return dataclasses.replace(plant, uncertainty=tuple(ranges.values()))


def with_uncertainty(plant: Plant, items: list[str] | tuple[str, ...], option: str = "--uncertain") -> Plant:
    """A copy of ``plant`` with uncertain ranges replaced or added, from ``FIELD=RANGE`` strings.

    ``RANGE`` is a uniform range as in ``--vary`` (``a..b`` or
    ``0.8x..1.2x``, relative to the plant's present value of the field). A
    field the plant already declares uncertain gets the new range in its
    place; a new field is added after the others. Each field may be given
    once.

    Raises:
        PlantError: one line naming ``option`` and the item: not
            ``FIELD=RANGE``, an unknown field, a field given twice, a bad
            range or one whose end lies outside the field's physical range.
    """
    ranges = {r.field: r for r in plant.uncertainty}
    seen: dict[str, str] = {}
    for item in items:
        field, sep, spec = item.partition("=")
        field, spec = field.strip(), spec.strip().replace(" ", "")
        label = f"{option} {item!r}"
        if not sep or not field or not spec:
            raise PlantError(f"{label}: expected FIELD=RANGE, e.g. pendulum.mass=0.8x..1.2x")
        if field in seen:
            raise PlantError(f"{label}: {field} is already given by {option} {seen[field]!r}; give each field once")
        ranges[field] = _uncertain_range(plant, field, spec, label)
        seen[field] = item
    return dataclasses.replace(plant, uncertainty=tuple(ranges.values()))


def _check_number(where: str, field: str, value: object, spec: FieldSpec) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PlantError(f"{where}: {field}: must be a number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:  # an integer too large for a float
        raise PlantError(f"{where}: {field}: must be in {spec.text()}, got an integer of {len(str(value))} digits") from None
    if not math.isfinite(value):
        raise PlantError(f"{where}: {field}: must be finite, got {value}")
    if not spec.accepts(value):
        raise PlantError(f"{where}: {field}: must be in {spec.text()}, got {value:g}")
    return value


def _section(where: str, raw: dict, section: str) -> dict[str, float]:
    table = raw[section] if section else raw
    prefix = f"{section}." if section else ""
    if section and not isinstance(table, dict):
        raise PlantError(f"{where}: [{section}] must be a table")
    out = {}
    for field, spec in _SCHEMA[section].items():
        if field not in table:
            if spec.required:
                raise PlantError(f"{where}: {prefix}{field}: missing")
            continue
        out[field] = _check_number(where, prefix + field, table[field], spec)
    return out


_FORCE_LIMIT_GONE = ("{where}: force.limit (a force, N) is no longer read: give force.command_limit, the largest |u| "
                     "the drive accepts (its largest force is then gain·command_limit){example}")


def _command_for(force: dict) -> str:
    """The command limit that keeps an old file's force range at its nominal gain, as a hint."""
    limit, gain = force.get("limit"), force.get("gain")
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (limit, gain))
    return f"; command_limit = {limit / gain:g} keeps {limit:g} N at gain {gain:g}" if numbers and gain else ""


def _from_raw(raw: dict, path: Path | None, where: str | None = None) -> Plant:
    where = where or (str(path) if path else "plant")
    known_top = set(_TEXT_FIELDS) | set(_SCHEMA[""]) | {s for s in _SCHEMA if s} | {"uncertainty", "uncertainty_sets"}
    for key, value in raw.items():
        if key not in known_top:
            raise PlantError(f"{where}: unknown key {key!r} (expected one of {', '.join(sorted(known_top))})")
        if isinstance(value, dict) and key in _SCHEMA:  # a section (a text or number given as a table is caught below)
            for sub in value:
                if key == "force" and sub == "limit":  # the old field: a force limit, where the limit is now on the command
                    raise PlantError(_FORCE_LIMIT_GONE.format(where=where, example=_command_for(value)))
                if sub not in _SCHEMA[key]:
                    raise PlantError(
                        f"{where}: unknown key {f'{key}.{sub}'!r} (expected one of {', '.join(_SCHEMA[key])})"
                    )
    for field in _TEXT_FIELDS:
        if field not in raw:
            raise PlantError(f"{where}: {field}: missing")
        if not isinstance(raw[field], str) or not raw[field].strip():
            raise PlantError(f"{where}: {field}: must be a non-empty string")
        if any(unicodedata.category(c) in ("Cc", "Zl", "Zp") for c in raw[field]):  # a line break breaks headers
            raise PlantError(f"{where}: {field}: must be one line of text without control characters, got "
                             f"{raw[field]!r}")
    for section in ("cart", "pendulum"):
        if section not in raw:
            raise PlantError(f"{where}: [{section}]: missing")
    if ("motor" in raw) == ("force" in raw):
        which = "both" if "motor" in raw else "neither"
        raise PlantError(f"{where}: needs exactly one of [motor] or [force], found {which}")

    top = _section(where, raw, "")
    cart = Cart(**_section(where, raw, "cart"))
    pend = _section(where, raw, "pendulum")
    if "inertia" not in pend:
        if pend["com_distance"] == 0:
            raise PlantError(f"{where}: pendulum.inertia: missing (needed when pendulum.com_distance = 0, "
                             f"a pendulum balanced on its pivot)")
        # Default: a uniform rod of length 2·com_distance, I = m·(2l)²/12.
        pend["inertia"] = pend["mass"] * pend["com_distance"] ** 2 / 3.0
        pend["inertia_given"] = False
        spec = _SCHEMA["pendulum"]["inertia"]
        if not spec.accepts(pend["inertia"]):
            raise PlantError(f"{where}: pendulum.com_distance: {pend['com_distance']:g} m gives the default inertia "
                             f"m·(2l)²/12 = {pend['inertia']:g} kg·m², outside {spec.text()}; give pendulum.inertia")
    motor = Motor(**_section(where, raw, "motor")) if "motor" in raw else None
    force = ForceDrive(**_section(where, raw, "force")) if "force" in raw else None
    plant = Plant(
        name=raw["name"],
        source=raw["source"],
        gravity=top["gravity"],
        cart=cart,
        pendulum=Pendulum(**pend),
        motor=motor,
        force=force,
        path=path,
    )
    if "uncertainty" in raw:  # checked against the plant's values, so last
        plant = dataclasses.replace(plant, uncertainty=_uncertainty_table(where, raw["uncertainty"], plant))
    if "uncertainty_sets" in raw:
        plant = dataclasses.replace(plant, uncertainty_sets=_uncertainty_sets(where, raw["uncertainty_sets"], plant))
    return plant


def _to_raw(plant: Plant) -> dict:
    raw: dict = {"name": plant.name, "source": plant.source, "gravity": plant.gravity}
    for section in ("cart", "pendulum", "motor", "force"):
        part = getattr(plant, section)
        if part is not None:  # fields() not asdict(): its deep copy of the numbers was a sweep sample's 0.1 ms
            raw[section] = {f.name: getattr(part, f.name) for f in dataclasses.fields(part)}
    pend = raw["pendulum"]
    if not pend.pop("inertia_given"):  # the rod's default: made again from the (changed) mass and length
        del pend["inertia"]
    return raw


def plant_names() -> list[str]:
    """Names of the plant files shipped in ``models/plants``."""
    return sorted(p.stem for p in plants_dir().glob("*.toml"))


def load_plant(name_or_path: str | Path) -> Plant:
    """Load a plant by shipped name (``"quanser_ip01"``) or by file path (a :class:`Plant` is given back as is).

    Raises:
        PlantError: the file is missing, is not valid TOML, or a value is
            missing, unknown, of the wrong type, non-finite or out of range.
    """
    if isinstance(name_or_path, Plant):
        return name_or_path
    if not isinstance(name_or_path, (str, Path)):
        raise PlantError(f"a plant is a shipped name, a plant file's path or a Plant; got {type(name_or_path).__name__}")
    text = str(name_or_path)
    path = Path(text)
    if not (path.suffix or path.exists() or "/" in text):  # a shipped name has no suffix: "rig.tom" is a path
        path = plants_dir() / f"{text}.toml"
        if not path.exists():
            raise PlantError(f"no plant named {text!r}; shipped plants: {', '.join(plant_names())}")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8-sig"))  # -sig: a byte-order mark is not an error
    except FileNotFoundError:
        raise PlantError(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise PlantError(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at position {exc.start})") from None
    except OSError as exc:
        raise PlantError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise PlantError(f"{path}: not valid TOML: {exc}") from None
    return _from_raw(raw, path)
