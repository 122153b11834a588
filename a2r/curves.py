"""Animation curves with Maya's key and tangent semantics: exact evaluation and per-frame sampling.

Times are in frames and values in the controller's own units. A tangent is stored, where it is
fixed, as a vector ``(dt, dv)`` in frames and value units pointing forward in time (for both the
in and the out side), so its slope is ``dv / dt`` per frame. On a weighted curve the vector is
also the Bezier handle: the control point sits a third of it away from the key, as in Maya.
Readers convert from the file's units (seconds, angles, weights) to this form.

How each tangent type resolves to a slope (per frame, at key ``i`` with neighbours ``i-1``, ``i+1``):

- ``fixed``: the stored vector's slope.
- ``linear``: in = secant to the previous key, out = secant to the next key (0 at the ends).
- ``flat``: 0.
- ``step``: out side holds the key's value until the next key; in side acts as flat.
- ``stepnext``: out side jumps to the next key's value right after this key; in side flat.
- ``spline``: (v[i+1] - v[i-1]) / (t[i+1] - t[i-1]); at an end, the secant to the one neighbour.
- ``clamped``: spline, but flat when either neighbour's value is within 0.05 of this key's
  (Maya's absolute tolerance); so keys of nearly equal value never overshoot each other.
- ``plateau``: flat at the ends and at local extrema; otherwise spline, made flat when its
  handle would pass a neighbour's value (after matching the gentler side's slope), so the curve
  never overshoots neighbouring keys.
- ``auto``: Maya's auto (legacy "auto span"): flat at the ends; otherwise the spline slope
  limited to 3x each adjacent secant and zero at extrema, so it never overshoots.
- ``slow`` / ``fast``: legacy types Maya no longer documents: the spline slope halved (eases
  into the key) or doubled (leaves it quickly).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from functools import cache
from itertools import repeat

import numpy as np

CLAMPED_TOLERANCE = 0.05
_SPAN_CURVED, _SPAN_LINEAR, _SPAN_STEP, _SPAN_STEPNEXT = range(4)


class Tangent(StrEnum):
    """Maya tangent types, by the words the .anim format uses."""

    FIXED = "fixed"
    LINEAR = "linear"
    FLAT = "flat"
    STEP = "step"
    STEPNEXT = "stepnext"
    SPLINE = "spline"
    CLAMPED = "clamped"
    PLATEAU = "plateau"
    AUTO = "auto"
    SLOW = "slow"
    FAST = "fast"


_TYPE_CODE = {kind: code for code, kind in enumerate(Tangent)}  # row order used by resolve_tangents
_KIND_OF_CODE = tuple(Tangent)


class Infinity(StrEnum):
    """How a curve extends before its first and after its last key."""

    CONSTANT = "constant"
    LINEAR = "linear"
    CYCLE = "cycle"
    CYCLE_RELATIVE = "cycleRelative"
    OSCILLATE = "oscillate"


class CurveKind(StrEnum):
    """What the curve drives (Maya animCurveTL, TA, TU)."""

    LINEAR = "linear"
    ANGULAR = "angular"
    UNITLESS = "unitless"


@dataclass(frozen=True, slots=True)
class Key:
    """One key: time (frames), value, tangent types, optional fixed tangent vectors and flags."""

    time: float
    value: float
    in_type: Tangent = Tangent.AUTO
    out_type: Tangent = Tangent.AUTO
    in_tangent: tuple[float, float] | None = None
    out_tangent: tuple[float, float] | None = None
    tan_locked: bool = True
    weight_locked: bool = False
    breakdown: bool = False


class Curve:
    """A sorted sequence of keys with infinities; evaluates like a Maya animCurve. Immutable.

    Held as columns (key times, values, tangent type codes), which is all evaluation needs; a
    reader that has the columns builds it with :meth:`from_columns`, and the :class:`Key` objects
    are then made only when ``keys`` is asked for (making them cost more than parsing a file).
    """

    __slots__ = ("weighted", "pre_infinity", "post_infinity", "kind", "_keys", "_columns", "_times", "_values", "_codes", "_resolved", "_spans")

    def __init__(
        self,
        keys: tuple[Key, ...] | list[Key] = (),
        weighted: bool = False,
        pre_infinity: Infinity = Infinity.CONSTANT,
        post_infinity: Infinity = Infinity.CONSTANT,
        kind: CurveKind = CurveKind.UNITLESS,
    ) -> None:
        keys = tuple(keys)
        in_codes = np.fromiter((_TYPE_CODE[k.in_type] for k in keys), dtype=np.int8, count=len(keys))
        out_codes = np.fromiter((_TYPE_CODE[k.out_type] for k in keys), dtype=np.int8, count=len(keys))
        times = np.array([k.time for k in keys], dtype=float)
        values = np.array([k.value for k in keys], dtype=float)
        self._set(keys, None, times, values, (in_codes, out_codes), weighted, pre_infinity, post_infinity, kind)

    @classmethod
    def from_columns(
        cls,
        times: np.ndarray | list[float],
        values: np.ndarray | list[float],
        in_types: list[Tangent],
        out_types: list[Tangent],
        tan_locked: list[bool],
        weight_locked: list[bool],
        breakdown: list[bool],
        weighted: bool = False,
        pre_infinity: Infinity = Infinity.CONSTANT,
        post_infinity: Infinity = Infinity.CONSTANT,
        kind: CurveKind = CurveKind.UNITLESS,
    ) -> Curve:
        """The curve of keys given column by column, none of them ``fixed`` (no tangent vectors)."""
        if Tangent.FIXED in in_types or Tangent.FIXED in out_types:
            raise ValueError("from_columns takes no fixed tangents: build the Keys with their vectors")
        curve = cls.__new__(cls)
        codes = (np.fromiter(map(_TYPE_CODE.__getitem__, in_types), dtype=np.int8, count=len(in_types)),
                 np.fromiter(map(_TYPE_CODE.__getitem__, out_types), dtype=np.int8, count=len(out_types)))
        columns = (in_types, out_types, tan_locked, weight_locked, breakdown)
        curve._set(None, columns, np.array(times, dtype=float), np.array(values, dtype=float), codes, weighted, pre_infinity, post_infinity, kind)
        return curve

    def _set(
        self, keys: tuple[Key, ...] | None, columns: tuple | None, times: np.ndarray, values: np.ndarray, codes: tuple[np.ndarray, np.ndarray],
        weighted: bool, pre_infinity: Infinity, post_infinity: Infinity, kind: CurveKind,
    ) -> None:
        """Check and store the columns (every constructor ends here); ``keys`` or ``columns`` make the Keys."""
        finite = np.isfinite(times) & np.isfinite(values)
        if not finite.all():
            i = int(np.argmin(finite))
            raise ValueError(f"key {i} has a non-finite time or value ({times[i]}, {values[i]})")
        rising = np.diff(times) > 0
        if not rising.all():
            i = int(np.argmin(rising)) + 1
            raise ValueError(f"key times must increase strictly: key {i} at {times[i]} follows {times[i - 1]}")
        for array in (times, values, *codes):
            array.flags.writeable = False  # shared by every caller: read only
        fields = {"weighted": bool(weighted), "pre_infinity": Infinity(pre_infinity), "post_infinity": Infinity(post_infinity), "kind": CurveKind(kind),
                  "_keys": keys, "_columns": columns, "_times": times, "_values": values, "_codes": codes, "_resolved": None, "_spans": None}
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Curve is immutable: cannot set {name!r}")

    def __reduce__(self):  # copies and pickles rebuild it from its keys
        return (Curve, (self.keys, self.weighted, self.pre_infinity, self.post_infinity, self.kind))

    def _identity(self) -> tuple:
        return (self.keys, self.weighted, self.pre_infinity, self.post_infinity, self.kind)

    def __eq__(self, other: object) -> bool:
        return self._identity() == other._identity() if isinstance(other, Curve) else NotImplemented

    def __hash__(self) -> int:
        return hash(self._identity())

    def __repr__(self) -> str:
        return (f"Curve(keys={self.keys!r}, weighted={self.weighted!r}, pre_infinity={self.pre_infinity!r}, "
                f"post_infinity={self.post_infinity!r}, kind={self.kind!r})")

    @property
    def keys(self) -> tuple[Key, ...]:
        """The keys, made from the columns on first use when the curve was built from them."""
        if self._keys is None:
            in_types, out_types, tan_locked, weight_locked, breakdown = self._columns
            n = len(self._times)
            keys = tuple(map(Key, self._times.tolist(), self._values.tolist(), in_types, out_types, repeat(None, n), repeat(None, n), tan_locked, weight_locked, breakdown))
            object.__setattr__(self, "_keys", keys)
        return self._keys

    @property
    def n_keys(self) -> int:
        """How many keys, without making Key objects."""
        return len(self._times)

    @property
    def times(self) -> np.ndarray:
        """Key times (frames), read only."""
        return self._times

    @property
    def values(self) -> np.ndarray:
        """Key values, read only."""
        return self._values

    def replace(self, **changes: object) -> Curve:
        """A copy with some of ``keys``, ``weighted``, ``pre_infinity``, ``post_infinity``, ``kind`` changed."""
        return Curve(**dict(zip(("keys", "weighted", "pre_infinity", "post_infinity", "kind"), self._identity())) | changes)

    def slopes(self) -> tuple[np.ndarray, np.ndarray]:
        """Resolved in and out slopes at every key, in value units per frame."""
        return self.tangents()[0:2]

    def sample(self, times: np.ndarray | list[float]) -> np.ndarray:
        """Evaluate at many times at once (vectorised); the workhorse of extraction and metrics."""
        return _sample(self, np.asarray(times, dtype=float))

    def evaluate(self, time: float) -> float:
        """Exact value at one time, infinities included."""
        return float(_sample(self, np.array([time], dtype=float))[0])

    def _span_kinds(self) -> np.ndarray:
        """Per span (key i to i+1): curved, linear, step or stepnext; cached like the handles."""
        if self._spans is None:
            in_codes, out_codes = self._codes
            out, next_in = out_codes[:-1], in_codes[1:]
            linear = _TYPE_CODE[Tangent.LINEAR]
            kinds = np.select(
                [out == _TYPE_CODE[Tangent.STEP], out == _TYPE_CODE[Tangent.STEPNEXT], (out == linear) & (next_in == linear)],
                [_SPAN_STEP, _SPAN_STEPNEXT, _SPAN_LINEAR],
                _SPAN_CURVED,
            )
            object.__setattr__(self, "_spans", kinds.astype(np.int8))
        return self._spans

    def _fixed_vectors(self, outside: bool) -> list[tuple[float, float] | None]:
        """Every key's stored in (or out) tangent vector; only keys can have them (see from_columns)."""
        return [k.out_tangent if outside else k.in_tangent for k in self.keys]

    def tangents(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(in slopes, out slopes, in handle lengths, out handle lengths), computed once per curve."""
        if self._resolved is None:
            object.__setattr__(self, "_resolved", resolve_tangents(self))
        return self._resolved


@dataclass(frozen=True, slots=True)
class Clip:
    """The curves of one file or shot, by controller (``node.attr``), at a frame rate.

    ``meta`` keeps what a format needs to write the file back faithfully (units, Maya version,
    curve node names) without the engine having to understand it.
    """

    fps: float
    curves: dict[str, Curve]
    meta: dict[str, str] = field(default_factory=dict)

    @property
    def frame_range(self) -> tuple[float, float]:
        """First and last key time over all curves."""
        starts = [c.times[0] for c in self.curves.values() if c.n_keys]
        ends = [c.times[-1] for c in self.curves.values() if c.n_keys]
        if not starts:
            return (0.0, 0.0)
        return (float(min(starts)), float(max(ends)))


# --- tangent resolution -------------------------------------------------------------------------


def _sign_no_zero(x: np.ndarray) -> np.ndarray:
    return np.where(x >= 0, 1.0, -1.0)


def _fixed_slope(vector: tuple[float, float] | None) -> float:
    # A vertical or missing vector gives slope 0, as Maya's Hermite evaluator does for x == 0.
    if vector is None or vector[0] == 0:
        return 0.0
    return vector[1] / vector[0]


def _plateau_flat(t: np.ndarray, v: np.ndarray, ends: np.ndarray, outside: bool) -> np.ndarray:
    """Where a plateau side becomes flat: at ``ends`` (first and last keys) always, elsewhere by its neighbours."""
    flat = np.ones(len(t), dtype=bool)
    if len(t) < 3:
        return flat
    tp, tk, tn = t[:-2], t[1:-1], t[2:]
    py, ny = v[:-2] - v[1:-1], v[2:] - v[1:-1]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # extrema give 0/0: masked below
        if not outside:
            # The in handle of the smooth tangent, relative to the key; flatten if it passes the
            # previous key, or (when the next side is gentler) passes the next side's slope.
            cp = (py - ny) * (tk - tp) / (3.0 * (tn - tp))
            gentler = (-ny / py) < ((tn - tk) / (tk - tp))
            limit = np.where(gentler, -ny * (tk - tp) / (tn - tk), py)
        else:
            cp = (ny - py) * (tn - tk) / (3.0 * (tn - tp))
            gentler = (-py / ny) < ((tk - tp) / (tn - tk))
            limit = np.where(gentler, -py * (tn - tk) / (tk - tp), ny)
        extremum = py * ny >= 0.0
        passes = ((limit >= 0.0) & (cp > limit)) | ((limit <= 0.0) & (cp < limit))
    flat[1:-1] = extremum | passes
    return flat | ends


def _auto_slopes(t: np.ndarray, v: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Maya's auto tangent: spline slope limited to 3x the adjacent secants, 0 at ``ends`` and extrema."""
    out = np.zeros(len(t))
    if len(t) < 3:
        return out
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # across two curves' keys: masked below
        target = (v[2:] - v[:-2]) / (t[2:] - t[:-2])
        prev3 = 3.0 * (v[1:-1] - v[:-2]) / (t[1:-1] - t[:-2])
        next3 = 3.0 * (v[2:] - v[1:-1]) / (t[2:] - t[1:-1])
    opposite = (_sign_no_zero(prev3) != _sign_no_zero(next3)) | (_sign_no_zero(target) != _sign_no_zero(next3))
    rising = np.minimum(np.minimum(target, next3), prev3)
    falling = np.maximum(np.maximum(target, next3), prev3)
    out[1:-1] = np.where(opposite, 0.0, np.where(next3 >= 0, rising, falling))
    return np.where(ends, 0.0, out)


def _neighbours(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each element's previous and next element (NaN past the ends)."""
    before, after = np.full(len(x), np.nan), np.full(len(x), np.nan)
    before[1:], after[:-1] = x[:-1], x[1:]
    return before, after


def resolve_tangents(curve: Curve) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Slopes (value/frame) and handle lengths (frames) of every key's in and out side.

    Handle lengths matter only on weighted curves: a fixed side keeps its own vector, every other
    side gets the length of its span, which puts the Bezier control point at a third of the span
    (the Hermite-equivalent default).
    """
    return resolve_many([curve])[0]


def resolve_many(curves: Sequence[Curve]) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """``resolve_tangents`` of each curve, computed in one pass over all their keys laid end to end.

    Every rule looks at a key's neighbours; a curve's first and last keys take the end rules, so
    no key ever looks into the next curve (those values are computed and thrown away).
    """
    sizes = [c.n_keys for c in curves]
    if not sum(sizes):
        return [tuple(np.zeros(0) for _ in range(4)) for _ in curves]
    t = np.concatenate([c.times for c in curves])
    v = np.concatenate([c.values for c in curves])
    starts = np.cumsum([0] + sizes[:-1])
    nonempty = np.array(sizes) > 0
    first = np.zeros(len(t), dtype=bool)
    last = np.zeros(len(t), dtype=bool)
    first[starts[nonempty]] = True
    last[(starts + sizes - 1)[nonempty]] = True
    ends = first | last
    t_before, t_after = _neighbours(t)
    v_before, v_after = _neighbours(v)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # across two curves' keys: masked below
        gap_before, gap_after = t - t_before, t_after - t
        secant_before, secant_after = (v - v_before) / gap_before, (v_after - v) / gap_after
        inner_spline = (v_after - v_before) / (t_after - t_before)
    # A lone key has spans of 1 and no slope; an end key's span and spline come from its one neighbour.
    span_prev = np.where(first, np.where(last, 1.0, gap_after), gap_before)
    span_next = np.where(last, np.where(first, 1.0, gap_before), gap_after)
    secant_prev = np.where(first, 0.0, secant_before)
    secant_next = np.where(last, 0.0, secant_after)
    spline = np.where(first, np.where(last, 0.0, secant_after), np.where(last, secant_before, inner_spline))

    @cache
    def clamped() -> np.ndarray:
        near = (~first & (np.abs(v - v_before) <= CLAMPED_TOLERANCE)) | (~last & (np.abs(v_after - v) <= CLAMPED_TOLERANCE))
        return np.where(near, 0.0, spline)

    auto = cache(lambda: _auto_slopes(t, v, ends))  # like clamped, the same on both sides: computed once

    def side(codes: np.ndarray, secant: np.ndarray, outside: bool, vectors: list[tuple[float, float] | None]) -> tuple[np.ndarray, np.ndarray]:
        # Each key takes its own type's slope; only the types present are computed.
        rows = {
            Tangent.LINEAR: lambda: secant,
            Tangent.FLAT: lambda: 0.0,
            Tangent.STEP: lambda: 0.0,
            Tangent.STEPNEXT: lambda: 0.0,
            Tangent.SPLINE: lambda: spline,
            Tangent.CLAMPED: clamped,
            Tangent.PLATEAU: lambda: np.where(_plateau_flat(t, v, ends, outside), 0.0, spline),
            Tangent.AUTO: auto,
            Tangent.SLOW: lambda: 0.5 * spline,
            Tangent.FAST: lambda: 2.0 * spline,
        }
        slope = np.zeros(len(t))
        length = (span_next if outside else span_prev).copy()
        for code in np.unique(codes).tolist():
            at = codes == code
            kind = _KIND_OF_CODE[code]
            if kind is Tangent.FIXED:  # a fixed side keeps its own vector
                for i in np.flatnonzero(at).tolist():
                    slope[i] = _fixed_slope(vectors[i])
                    if vectors[i] is not None:
                        length[i] = vectors[i][0]
            else:
                row = rows[kind]()
                slope[at] = row[at] if isinstance(row, np.ndarray) else row
        return slope, length

    fixed = _TYPE_CODE[Tangent.FIXED]

    def vectors(curve: Curve, outside: bool) -> list[tuple[float, float] | None]:
        has_fixed = (curve._codes[outside] == fixed).any()  # a curve without makes no Key objects
        return curve._fixed_vectors(outside) if has_fixed else [None] * curve.n_keys

    sides = []
    for secant, outside in ((secant_prev, False), (secant_next, True)):
        codes = np.concatenate([c._codes[outside] for c in curves])  # _codes: (in, out)
        stored = [vector for c in curves for vector in vectors(c, outside)] if (codes == fixed).any() else []
        sides.append(side(codes, secant, outside, stored))
    (in_slope, in_len), (out_slope, out_len) = sides
    cuts = starts[1:]
    return list(zip(*(np.split(x, cuts) for x in (in_slope, out_slope, in_len, out_len))))


# --- evaluation ---------------------------------------------------------------------------------


def _bezier_param(x0: np.ndarray, x1: np.ndarray, x2: np.ndarray, x3: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Solve the Bezier time polynomial for its parameter by bisection (x is monotone: see below)."""
    lo = np.zeros_like(x)
    hi = np.ones_like(x)
    for _ in range(60):  # 2**-60 of a span: far below the 1e-9 we promise
        mid = 0.5 * (lo + hi)
        m = 1.0 - mid
        xm = m * m * m * x0 + 3 * m * m * mid * x1 + 3 * m * mid * mid * x2 + mid * mid * mid * x3
        below = xm < x
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def _span_index(curve: Curve, t: np.ndarray) -> np.ndarray:
    """The span (index of its first key) each time falls in; times outside use the end spans."""
    return np.clip(np.searchsorted(curve.times, t, side="right") - 1, 0, len(curve.times) - 2)


def _segments(kt: np.ndarray, kv: np.ndarray, tangents: tuple[np.ndarray, ...], span_kinds: np.ndarray, weighted: bool, idx: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Values for times inside their span [kt[idx], kt[idx + 1]].

    The key arrays may hold several curves end to end (``sample_many``): ``idx`` never points at a
    curve's last key, so a span never crosses into the next curve. ``span_kinds[i]`` is the kind of
    the span starting at key ``i``.
    """
    in_slope, out_slope, in_len, out_len = tangents
    t0, t1 = kt[idx], kt[idx + 1]
    v0, v1 = kv[idx], kv[idx + 1]
    m0, m1 = out_slope[idx], in_slope[idx + 1]
    h = t1 - t0

    if weighted:
        # Control points a third of each handle away from its key; their times are clamped into the
        # span, which keeps the time polynomial monotone so one parameter solves each time.
        ox, ix = out_len[idx] / 3.0, in_len[idx + 1] / 3.0
        x1 = np.clip(t0 + ox, t0, t1)
        x2 = np.clip(t1 - ix, t0, t1)
        y1 = v0 + m0 * ox
        y2 = v1 - m1 * ix
        u = _bezier_param(t0, x1, x2, t1, t)
        w = 1.0 - u
        values = w * w * w * v0 + 3 * w * w * u * y1 + 3 * w * u * u * y2 + u * u * u * v1
    else:
        s = (t - t0) / h
        s2, s3 = s * s, s * s * s
        values = (2 * s3 - 3 * s2 + 1) * v0 + (s3 - 2 * s2 + s) * h * m0 + (-2 * s3 + 3 * s2) * v1 + (s3 - s2) * h * m1

    span_kind = span_kinds[idx]
    values = np.where(span_kind == _SPAN_LINEAR, v0 + (t - t0) * (v1 - v0) / h, values)
    values = np.where(span_kind == _SPAN_STEP, v0, values)
    values = np.where(span_kind == _SPAN_STEPNEXT, v1, values)
    # Keys are hit exactly, whatever the span's interpolation.
    values = np.where(t == t0, v0, values)
    return np.where(t >= t1, v1, values)


def _sample(curve: Curve, t: np.ndarray) -> np.ndarray:
    n = curve.n_keys
    if n == 0:
        return np.zeros_like(t)
    if n == 1:
        return np.full_like(t, curve.values[0])
    first, last = float(curve.times[0]), float(curve.times[-1])
    span = last - first
    in_slope, out_slope, _, _ = curve.tangents()

    inner = np.clip(t, first, last)
    offset = np.zeros_like(t)
    linear_extra = np.zeros_like(t)
    for infinity, outside, edge_slope, edge_time in (
        (curve.pre_infinity, t < first, in_slope[0], first),
        (curve.post_infinity, t > last, out_slope[-1], last),
    ):
        if not outside.any() or infinity is Infinity.CONSTANT:
            continue
        if infinity is Infinity.LINEAR:
            linear_extra = np.where(outside, (t - edge_time) * edge_slope, linear_extra)
            continue
        cycles = np.floor((t - first) / span)
        phase = (t - first) - cycles * span
        if infinity is Infinity.OSCILLATE:
            mirrored = np.mod(cycles, 2) == 1
            local = np.where(mirrored, last - phase, first + phase)
        else:
            local = first + phase
        inner = np.where(outside, local, inner)
        if infinity is Infinity.CYCLE_RELATIVE:
            offset = np.where(outside, cycles * (curve.values[-1] - curve.values[0]), offset)
    spans = _segments(curve.times, curve.values, curve.tangents(), curve._span_kinds(), curve.weighted, _span_index(curve, inner), inner)
    return spans + offset + linear_extra


def sample_many(curves: Sequence[Curve], times: np.ndarray | list[float]) -> np.ndarray:
    """Every curve at the same times, shape (curves, times): what ``Curve.sample`` gives, row by row.

    Extraction samples some thirty curves per shot, where numpy's per-call cost outweighs the
    arithmetic: the common curves (unweighted, two keys or more, constant infinities) are
    evaluated together in one pass over their keys laid end to end; the others one by one.
    """
    t = np.asarray(times, dtype=float)
    out = np.empty((len(curves), t.size))
    together = []
    for row, curve in enumerate(curves):
        constant = curve.pre_infinity is Infinity.CONSTANT and curve.post_infinity is Infinity.CONSTANT
        if curve.n_keys >= 2 and not curve.weighted and constant:
            together.append(row)
        else:
            out[row] = curve.sample(t)
    if not together:
        return out
    batch = [curves[row] for row in together]
    offsets = np.cumsum([0] + [c.n_keys for c in batch[:-1]])
    inner = np.stack([np.clip(t, c.times[0], c.times[-1]) for c in batch])  # (C, T): constant infinity holds the end keys
    idx = np.stack([_span_index(c, row) for c, row in zip(batch, inner)]) + offsets[:, None]  # (C, T) into the joined keys
    kt = np.concatenate([c.times for c in batch])
    kv = np.concatenate([c.values for c in batch])
    unresolved = [c for c in batch if c._resolved is None]
    for curve, resolved in zip(unresolved, resolve_many(unresolved)):
        object.__setattr__(curve, "_resolved", resolved)
    tangents = tuple(np.concatenate(side) for side in zip(*(c.tangents() for c in batch)))
    # Each curve's span kinds, padded at its last key (never a span start) so they index like its keys.
    span_kinds = np.concatenate([np.append(c._span_kinds(), _SPAN_CURVED) for c in batch])
    out[together] = _segments(kt, kv, tangents, span_kinds, False, idx.ravel(), inner.ravel()).reshape(len(batch), t.size)
    return out
