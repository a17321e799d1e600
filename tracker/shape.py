"""Hand shapes: a hand's dimensions from anthropometric measures, and an adult population.

A `HandShape` is two measures anyone can take with a ruler, hand length (wrist crease to
the tip of the middle finger) and hand breadth (across the palm at the metacarpal heads),
plus optional per-link factors for an individual whose proportions differ. The hand
models (`HandModel.mouse(shape=...)`, `HandModel.full(shape=...)`) turn it into geometry:

- **Lengths follow hand length.** Buchholz, Armstrong & Goldstein (1992, "Anthropometric
  data for describing the kinematics of the human hand", Ergonomics 35(3):261-273) found
  the length of every kinematic segment (joint centre to joint centre) a fixed fraction of
  hand length, and the axial position of the MCP joints (from the wrist crease) too. So
  every link length, and every anchor's distal (palm x) position, scales with
  ``hand_length / NOMINAL_HAND_LENGTH``. The fractions are the preset hand's own; they
  are compared with Buchholz et al.'s published coefficients in `BUCHHOLZ_1992` (the
  preset's finger links lie within 15% of them, pinned by a test).
- **Widths follow hand breadth.** The same paper places the MCP joints across the hand
  (radio-ulnar) as fractions of hand breadth, and Buchholz & Armstrong's ellipsoid model
  of the segments (1991, "An ellipsoidal representation of human hand anthropometry",
  Human Factors 33(4):429-441) scales segment breadth and depth with hand breadth. So the
  link radii, the anchors' lateral (palm z) and dorsal (palm y) positions and the palm's
  width and thickness scale with ``hand_breadth / NOMINAL_HAND_BREADTH``.
- ``link_scale={"index_middle": 1.1}`` multiplies single links on top (names as
  `HandModel.link_names`: ``{finger}_{proximal|middle|distal}``, the thumb's
  ``thumb_{metacarpal|proximal|distal}``).

`HandShape()` is the preset hand exactly (factors of exactly 1). `HandShape.sample(rng)`
draws from `ANSUR_II`, the 2012 anthropometric survey of U.S. Army personnel.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from statistics import NormalDist
from types import MappingProxyType

import numpy as np

from tracker import checks

NOMINAL_HAND_LENGTH = 0.183
"""Hand length of the preset hands (m). The full preset's middle finger reaches 94.0 mm from
its MCP joint to the tip centre plus a 7.4 mm tip radius; Buchholz et al. (1992) put the
middle MCP joint at 0.446 of hand length from the wrist crease, so the hand length is
101.4 mm / (1 - 0.446) = 183.0 mm (the 58th percentile of ANSUR II women, the 15th of men)."""
NOMINAL_HAND_BREADTH = 0.081
"""Hand breadth of the preset hands (m): across the full preset's index and little finger
bases at their MCP joints, 80.9 mm (the 76th percentile of ANSUR II women, the 5th of men)."""

HAND_LENGTH_LIMITS = (0.10, 0.30)
"""Accepted hand lengths (m): far beyond any adult (ANSUR II measured 145-239 mm)."""
HAND_BREADTH_LIMITS = (0.05, 0.15)
"""Accepted hand breadths (m): far beyond any adult (ANSUR II measured 67-105 mm)."""
LINK_SCALE_LIMITS = (0.5, 2.0)
"""Accepted per-link factors."""

LINK_NAMES = (*(f"{f}_{s}" for f in ("index", "middle", "ring", "little") for s in ("proximal", "middle", "distal")),
              "thumb_metacarpal", "thumb_proximal", "thumb_distal")
"""Every link name a shape may scale (the full hand's; the mouse hand has a subset)."""

BUCHHOLZ_1992 = MappingProxyType({
    "index": (0.245, 0.143, 0.097),
    "middle": (0.266, 0.170, 0.108),
    "ring": (0.244, 0.165, 0.107),
    "little": (0.204, 0.117, 0.093),
})
"""Buchholz, Armstrong & Goldstein (1992), segment lengths of the four fingers (proximal,
middle, distal kinematic segment) as fractions of hand length, for comparison with the
preset's proportions."""


@dataclass(frozen=True)
class SexStatistics:
    """Hand length and breadth of one sex in a survey (m)."""

    n: int
    """Subjects measured."""
    length_mean: float
    """Mean hand length (m)."""
    length_sd: float
    """Standard deviation of hand length (m)."""
    breadth_mean: float
    """Mean hand breadth (m)."""
    breadth_sd: float
    """Standard deviation of hand breadth (m)."""
    correlation: float
    """Pearson correlation of hand length and breadth."""

    def covariance(self) -> np.ndarray:
        """Covariance (2, 2) of (length, breadth) (m²)."""
        c = self.correlation * self.length_sd * self.breadth_sd
        return np.array([[self.length_sd**2, c], [c, self.breadth_sd**2]])


@dataclass(frozen=True)
class Population:
    """An adult population of hands: a named survey's statistics by sex, mixed in equal numbers."""

    name: str
    """Short name (``"ansur2"``)."""
    source: str
    """The survey, cited."""
    female: SexStatistics
    """Women's hands."""
    male: SexStatistics
    """Men's hands."""

    def sex(self, sex: str) -> SexStatistics:
        if sex not in ("female", "male"):
            raise ValueError(f"sex must be 'female' or 'male', got {sex!r}")
        return self.female if sex == "female" else self.male

    def mean(self) -> tuple[float, float]:
        """Mean (length, breadth) of the equal mix of women and men (m)."""
        return ((self.female.length_mean + self.male.length_mean) / 2,
                (self.female.breadth_mean + self.male.breadth_mean) / 2)

    def log_scale_prior(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean (2,) and covariance (2, 2) of (log length factor, log breadth factor) relative
        to the nominal hand over the equal mix (moments of the mixture, linearised in log)."""
        means = np.array([[s.length_mean, s.breadth_mean] for s in (self.female, self.male)])
        mix_mean = means.mean(axis=0)
        within = (self.female.covariance() + self.male.covariance()) / 2
        between = np.cov(means.T, bias=True)
        cov = (within + between) / np.outer(mix_mean, mix_mean)
        return np.log(mix_mean / (NOMINAL_HAND_LENGTH, NOMINAL_HAND_BREADTH)), cov


ANSUR_II = Population(
    name="ansur2",
    source="ANSUR II: Gordon, Blackwell, Bradtmiller et al. (2014), 2012 Anthropometric Survey of "
           "U.S. Army Personnel: Methods and Summary Statistics, NATICK/TR-15/007; statistics computed "
           "from its public data release (ANSUR_II_FEMALE_Public.csv, ANSUR_II_MALE_Public.csv: columns "
           "handlength, handbreadth, mm; unweighted, sample SD)",
    female=SexStatistics(n=1986, length_mean=0.18108, length_sd=0.01006, breadth_mean=0.07815,
                         breadth_sd=0.00384, correlation=0.570),
    male=SexStatistics(n=4082, length_mean=0.19328, length_sd=0.00995, breadth_mean=0.08826,
                       breadth_sd=0.00439, correlation=0.582),
)
"""The 2012 U.S. Army survey (6068 adults, 1986 women and 4082 men), mixed 1:1 by sex."""

POPULATIONS = MappingProxyType({ANSUR_II.name: ANSUR_II})
"""Populations by name."""


def find_population(name: str | Population) -> Population:
    """A population by name (or itself); ValueError listing the names when unknown."""
    if isinstance(name, Population):
        return name
    if not isinstance(name, str) or name not in POPULATIONS:
        raise ValueError(f"unknown population {name!r}; choose one of {tuple(POPULATIONS)}")
    return POPULATIONS[name]


def _check_range(what: str, value: float, limits: tuple[float, float], unit: str = "") -> float:
    # A string or a bool is a caller's mistake, not a measure: float("0.19") would pass it.
    if isinstance(value, str | bytes | bool | np.bool_):
        raise ValueError(f"{what} must be a number, got {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{what} must be a number, got {value!r}") from err
    if not (limits[0] <= value <= limits[1]):
        raise ValueError(f"{what} must be within {limits[0]:g}-{limits[1]:g}{unit}, got {value!r}")
    return value


class _LinkScale(dict):
    """A read-only dict of link factors (`HandShape.link_scale`): a dict to JSON, pickle and
    `dict(...)`, but its items cannot change once the shape checked them."""

    def _read_only(self, *args, **kwargs):
        raise TypeError("HandShape.link_scale is read-only; make a new HandShape(link_scale=...)")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _read_only  # type: ignore[assignment]
    __ior__ = _read_only  # type: ignore[assignment]

    def __reduce__(self):
        return (_LinkScale, (dict(self),))

    def __copy__(self) -> _LinkScale:
        return self

    def __deepcopy__(self, memo: dict) -> _LinkScale:
        return self


@dataclass(frozen=True)
class HandShape:
    """A hand's dimensions (see the module docstring for how they become geometry)."""

    hand_length: float = NOMINAL_HAND_LENGTH
    """Wrist crease to the tip of the middle finger (m), within HAND_LENGTH_LIMITS."""
    hand_breadth: float = NOMINAL_HAND_BREADTH
    """Across the palm at the metacarpal heads (m), within HAND_BREADTH_LIMITS."""
    link_scale: Mapping[str, float] = field(default_factory=dict)
    """Link name (LINK_NAMES) -> factor on that link's length, within LINK_SCALE_LIMITS."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "hand_length", _check_range("hand_length", self.hand_length, HAND_LENGTH_LIMITS, " m"))
        object.__setattr__(self, "hand_breadth",
                           _check_range("hand_breadth", self.hand_breadth, HAND_BREADTH_LIMITS, " m"))
        if not isinstance(self.link_scale, Mapping):
            raise ValueError("link_scale must be a mapping of link name to factor, "
                             f"got {type(self.link_scale).__name__}")
        scales = {}
        for name, factor in self.link_scale.items():
            if name not in LINK_NAMES:
                raise ValueError(f"unknown link {name!r} in link_scale; links are {LINK_NAMES}")
            scales[name] = _check_range(f"link_scale[{name!r}]", factor, LINK_SCALE_LIMITS)
        # Sorted and copied, read-only like the rest of the frozen shape (a factor set later
        # would skip the checks above and change the hash); it pickles and deep-copies, as
        # envs and studies need.
        object.__setattr__(self, "link_scale", _LinkScale(sorted(scales.items())))

    def __hash__(self) -> int:
        return hash((self.hand_length, self.hand_breadth, tuple(self.link_scale.items())))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, HandShape):
            return NotImplemented
        return (self.hand_length, self.hand_breadth, dict(self.link_scale)) == (
            other.hand_length, other.hand_breadth, dict(other.link_scale))

    @property
    def length_factor(self) -> float:
        """hand_length relative to the nominal hand."""
        return self.hand_length / NOMINAL_HAND_LENGTH

    @property
    def breadth_factor(self) -> float:
        """hand_breadth relative to the nominal hand."""
        return self.hand_breadth / NOMINAL_HAND_BREADTH

    def link_factor(self, link: str) -> float:
        """The factor on link `link`'s length (1 when not scaled)."""
        return float(self.link_scale.get(link, 1.0))

    def as_dict(self) -> dict:
        """Plain numbers, for info dicts and JSON."""
        return {"hand_length": self.hand_length, "hand_breadth": self.hand_breadth,
                "link_scale": dict(self.link_scale)}

    @classmethod
    def sample(cls, rng: np.random.Generator, population: str | Population = "ansur2",
               sex: str | None = None) -> HandShape:
        """A hand drawn from `population`: the sex at random in equal numbers (or `sex`,
        "female" or "male"), then (length, breadth) from that sex's bivariate normal. Link
        proportions are the proportional model's (no per-link variation)."""
        checks.generator("rng", rng)
        pop = find_population(population)
        stats = pop.sex(sex if sex is not None else ("female" if rng.random() < 0.5 else "male"))
        mean = np.array([stats.length_mean, stats.breadth_mean])
        while True:  # the limits are > 6 SD away: the loop runs once but for a freak draw
            length, breadth = rng.multivariate_normal(mean, stats.covariance())
            if HAND_LENGTH_LIMITS[0] <= length <= HAND_LENGTH_LIMITS[1] and (
                    HAND_BREADTH_LIMITS[0] <= breadth <= HAND_BREADTH_LIMITS[1]):
                return cls(hand_length=float(length), hand_breadth=float(breadth))

    @classmethod
    def percentile(cls, p: float, sex: str, population: str | Population = "ansur2") -> HandShape:
        """The hand whose length and breadth both lie at percentile `p` (0-100, exclusive)
        of `sex` in `population` (normal quantiles)."""
        if not 0 < checks.number("percentile", p) < 100:
            raise ValueError(f"percentile must be within 0-100 (exclusive), got {p!r}")
        stats = find_population(population).sex(sex)
        z = NormalDist().inv_cdf(p / 100)
        return cls(hand_length=stats.length_mean + z * stats.length_sd,
                   hand_breadth=stats.breadth_mean + z * stats.breadth_sd)
