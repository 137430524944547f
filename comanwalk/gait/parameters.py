"""The one registry of gait parameters (`docs/design.md` "Seams"): what is searched, and
how every other place names it.

Each :class:`GaitParameter` says, once, what the rest of the package used to spell by hand:
the store column, the symbol and words of the figures' axes and of the text summaries, the
unit, the :class:`~comanwalk.gait.planner.GaitConfig` attribute that holds its search box,
the :class:`~comanwalk.gait.pattern.PatternConfig` field it sets, and the store's schema
version that added its column. :data:`PARAMETERS` lists them in order: θ = (step size L,
lateral sway A) first, in the paper's order (§3; the footstep plan takes them as arguments),
then the pattern settings comanwalk may search besides (``gait.extra_parameters``, an
extension: the paper fixes them).

Derived from it: the planner's :data:`~comanwalk.gait.planner.BASE_PARAMETERS` and
:data:`~comanwalk.gait.planner.EXTRA_PARAMETERS` and ``GaitConfig``'s checks of
``extra_parameters``, the store's parameter columns (:mod:`comanwalk.runs.columns`), the
``learn --search`` help, the axis labels of the figures and the names of
:mod:`comanwalk.analysis.scan`. The derived pieces read this module when they are called (or,
for module constants such as the store schema, when they are imported), so a test can add an
entry with ``monkeypatch`` and see them follow.

A pure module: no numpy even.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "BASE",
    "EXTRA",
    "PARAMETERS",
    "LATERAL_SWAY",
    "STEP_SIZE",
    "GaitParameter",
    "box_fields",
    "extra_names",
    "get",
    "label",
    "names",
    "short",
    "unit",
]


@dataclass(frozen=True)
class GaitParameter:
    """One searchable gait parameter.

    Attributes:
        name: its store column (``trials.parquet``) and, for an extra, the
            :class:`~comanwalk.gait.pattern.PatternConfig` field of the same name; SI unit in
            the name (``_m``) where it has one.
        symbol: its symbol in the figures and the paper (``L``, ``A``, ``z_c``).
        words: what it is called on an axis (``step size``).
        short: the shorter words of the sensitivity summary and figure (``sway``).
        unit: ``m`` for a length, ``-`` for a ratio.
        box: the :class:`~comanwalk.gait.planner.GaitConfig` attribute holding its search box
            ``(low, high)`` (a TOML key of ``[gait]``).
        pattern_field: the :class:`~comanwalk.gait.pattern.PatternConfig` field a searched
            value replaces; ``None`` for θ, which the footstep plan takes as arguments.
        description: one line for help texts.
        column_version: the store's schema version (:data:`comanwalk.runs.columns.SCHEMA_VERSION`)
            that added its column: 1 for θ, 2 for the first extras. A new parameter's column is
            a new schema group, so it takes the next version.
        default_box: an extra's default search box ``(low, high)`` in its unit: the
            ``GaitConfig`` field ``box`` is made from it (:func:`box_fields`), so an extra
            needs no field written by hand. ``None`` for θ, whose boxes are the paper's and
            written in ``GaitConfig`` itself.
    """

    name: str
    symbol: str
    words: str
    short: str
    unit: str
    box: str
    pattern_field: str | None
    description: str
    column_version: int
    default_box: tuple[float, float] | None = None

    @property
    def label(self) -> str:
        """The axis label: words, symbol and unit, e.g. ``step size L [m]``."""
        return f"{self.words} {self.symbol} [{self.unit}]"

    @property
    def is_extra(self) -> bool:
        """Whether it is searched as a pattern setting besides θ (it has a pattern field)."""
        return self.pattern_field is not None


#: Every searchable gait parameter: θ in the paper's order, then the extras.
PARAMETERS: tuple[GaitParameter, ...] = (
    GaitParameter(
        name="step_size_m",
        symbol="L",
        words="step size",
        short="step size",
        unit="m",
        box="step_size_bounds_m",
        pattern_field=None,
        description="forward distance between successive footholds",
        column_version=1,
    ),
    GaitParameter(
        name="lateral_sway_m",
        symbol="A",
        words="lateral sway",
        short="sway",
        unit="m",
        box="sway_bounds_m",
        pattern_field=None,
        description="amplitude of the ZMP reference's side-to-side motion",
        column_version=1,
    ),
    GaitParameter(
        name="com_height_m",
        symbol="z_c",
        words="CoM height",
        short="CoM height",
        unit="m",
        box="com_height_bounds_m",
        pattern_field="com_height_m",
        description="the cart-table model's CoM height",
        column_version=2,
        # Measured with planner.plan at 0.05 m/s, sway 5 cm: 0.44 m still plans, above
        # 0.53 m the legs cannot reach the initial stance, and 10-12 cm steps become
        # unreachable from 0.52 m (those trials are infeasible, not refused).
        default_box=(0.44, 0.53),
    ),
    GaitParameter(
        name="double_support_fraction",
        symbol="f",
        words="double-support fraction",
        short="double support",
        unit="-",
        box="double_support_fraction_bounds",
        pattern_field="double_support_fraction",
        description="share of the step period with both feet on the ground",
        column_version=2,
        default_box=(0.10, 0.60),
    ),
    GaitParameter(
        name="swing_height_m",
        symbol="h",
        words="swing height",
        short="swing height",
        unit="m",
        box="swing_height_bounds_m",
        pattern_field="swing_height_m",
        description="apex of the swing foot's path above the ground",
        column_version=2,
        default_box=(0.01, 0.06),
    ),
)

#: θ = (step size, lateral sway): the parameters the paper searches.
BASE: tuple[GaitParameter, ...] = tuple(p for p in PARAMETERS if not p.is_extra)
#: θ's two parameters by name, for the places that draw or write exactly these two (the
#: figures' step × sway axes).
STEP_SIZE, LATERAL_SWAY = BASE
#: The pattern settings that may be searched besides θ (``gait.extra_parameters``).
EXTRA: tuple[GaitParameter, ...] = tuple(p for p in PARAMETERS if p.is_extra)


def box_fields(cls: type) -> type:
    """Give the class ``cls`` (``GaitConfig``, before ``@dataclass`` makes it one) a field
    per extra parameter: named its ``box``, typed ``tuple[float, float]``, its default the
    entry's ``default_box``, in registry order after the fields written in the class (so the
    configuration's TOML keys and their order come out of this registry)."""
    for p in EXTRA:
        if p.default_box is None:
            raise ValueError(f"gait parameter {p.name} is searched but has no default_box")
        cls.__annotations__[p.box] = "tuple[float, float]"
        setattr(cls, p.box, tuple(float(v) for v in p.default_box))
    return cls


def names(params: tuple[GaitParameter, ...] | None = None) -> tuple[str, ...]:
    """The names (store columns) of ``params`` (default: every parameter, in order)."""
    return tuple(p.name for p in (PARAMETERS if params is None else params))


def extra_names() -> tuple[str, ...]:
    """The names of the extras, in registry order (what ``gait.extra_parameters`` accepts)."""
    return names(EXTRA)


def get(name: str) -> GaitParameter:
    """The parameter called ``name``.

    Raises:
        KeyError: no such parameter.
    """
    for p in PARAMETERS:
        if p.name == name:
            return p
    raise KeyError(f"no gait parameter {name!r}; known: {', '.join(names())}")


def label(name: str) -> str:
    """The axis label of a parameter, e.g. ``label("step_size_m") == "step size L [m]"``."""
    return get(name).label


def short(name: str) -> str:
    """The short words of a parameter (``sway``); an unknown name is returned as it is."""
    try:
        return get(name).short
    except KeyError:
        return name


def unit(name: str) -> str:
    """The unit of a parameter: ``m`` or ``-``. An unknown name is a length when it ends in
    ``_m`` (the package's naming rule), else ``-``."""
    try:
        return get(name).unit
    except KeyError:
        return "m" if name.endswith("_m") else "-"
