"""The demo animator's mouth: jaw, lips and tongue tracks keyed from the shot's phones.

``speech_poses`` gives every segment its coarticulated mouth shape, ``speech_track`` keys one
mouth track (``jaw``, ``lips`` or ``tongue``) from those shapes, the way a lip-sync animator does:

- **Visemes.** Every ARPAbet phone has a mouth shape (``VISEMES``): jaw open by vowel height,
  lips wide for IY/EH, rounded for UW/OW/W, closed for P/B/M, the lower lip under the teeth for
  F/V, the tongue tip up for T/D/N/L/TH/DH. Unstressed and short vowels open less.
- **Coarticulation.** A consonant shows its own shape only as much as it dominates its track
  (``DOMINANCE``); the rest comes from the neighbouring vowels (mostly the next: lips round
  before the "oo" of "too"), and weak ones (T, K, HH on the lips) get no lip key at all. The jaw
  closes once per consonant cluster. Phones shorter than ``merge_frames`` get no key of their
  own: they blend into the nearest key. Bilabials are the exception: every P/B/M gets a closed
  key (lips fully closed, jaw nearly shut) on a whole frame inside the phone, held to the
  phone's end if it is long, so the lips are closed during every bilabial; a vowel between two
  closures keys however short it is, so the lips part between them.
- **Sparse keys with anticipation.** Keys land on whole frames, at least ``lips_key_gap`` (lips)
  or ``jaw_key_gap`` (jaw, smoother) frames apart, typically every 2-6 frames. Mouth keys lead
  the sound: lips by ``lips_lead_frames`` (1-3), the jaw often a frame less (it trails the lips).
  Where keys compete for a frame, the visually important ones win (bilabials, then lip shapes
  such as F/V/W, then stressed vowels, vowels, other consonants); keys always keep the order
  of their phones.
- **Holds.** Long vowels get two keys of nearly equal value (the shape settles a few percent):
  a hold, then the release into the next shape. A mouth shape far from the next key is held
  until 3-4 frames before it instead of drifting. Diphthongs (AY, AW, OY, EY, OW) key their
  off-glide.
- **Pauses.** In a silence of at least ``pause_s`` the mouth settles, a few frames after the
  sound stops, into a rest pose or (``pause_closed_share`` of pauses: 0 or 1 in a house style)
  lips together, and holds it with a second key of the same value on flat tangents until the
  next phrase's anticipation, as an animator keys a pause: nothing moves in between. A few long
  pauses end their hold a little open (``BREATH_POSE``), the breath before the next phrase.
- **Tongue.** The tip goes up for T/D/N/L/TH/DH (and CH/JH), out between the teeth for TH/DH,
  down for K/G/NG, and back to rest on the next phone that does not need it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from a2r.demo.keying import Segment, Shot, TrackKey, clip_channels
from a2r.demo.phonetics import BILABIALS, DOMINANCE, OFFGLIDES, TIP_UP, VISEMES
from a2r.demo.style import (
    ARTICULATION,
    BREATH_POSE,
    CLOSED_POSE,
    JAW_AMPLITUDE,
    JAW_CHANNELS,
    LIP_CHANNELS,
    REST_OFFSETS,
    REST_POSE,
    SPEECH_OFFSETS,
    TONGUE_CHANNELS,
    TRACKS,
)

__all__ = ["speech_poses", "speech_track"]


@dataclass
class _Cand:
    """A key a track would like: preferred frame, the window it may move in, its priority."""

    pref: int
    lo: int
    hi: int
    priority: float
    values: dict[str, float]
    kind: str
    seg: int | None = None
    holdable: bool = False
    lead: int = 0


def _vowel_pose(seg: Segment, base: str, shot: Shot, fps: float) -> dict[str, float]:
    """A vowel's shape with stress, length and emotion applied (before offsets)."""
    pose = dict(VISEMES[base])
    stress_jaw = {1: 1.0, 2: 0.9, 0: 0.75}[seg.stress if seg.stress is not None else 2]
    stress_lips = {1: 1.0, 2: 0.95, 0: 0.85}[seg.stress if seg.stress is not None else 2]
    undershoot = min(1.0, 0.7 + 0.075 * seg.dur)  # short vowels do not reach the full shape
    artic = shot.blend(ARTICULATION)
    out = {}
    for ch, v in pose.items():
        if ch == "jaw_open":
            out[ch] = v * stress_jaw * undershoot * shot.blend(JAW_AMPLITUDE) * shot.style.jaw_amplitude
        else:
            out[ch] = v * stress_lips * undershoot * artic
    return out


def speech_poses(segs: list[Segment], shot: Shot) -> list[dict[str, float]]:
    """Every segment's coarticulated mouth shape (jaw, lips, tongue channels), emotion included."""
    fps = shot.fps
    vowel_pose: dict[int, dict[str, float]] = {
        i: _vowel_pose(s, s.base, shot, fps) for i, s in enumerate(segs) if s.vowel
    }
    speech_offset = shot.speech_offset = shot.blend_pose(SPEECH_OFFSETS)
    rest = {**REST_POSE}
    for ch, v in shot.blend_pose(REST_OFFSETS).items():
        rest[ch] = rest.get(ch, 0.0) + v
    jaw_amp = shot.blend(JAW_AMPLITUDE) * shot.style.jaw_amplitude
    artic = shot.blend(ARTICULATION)
    mouth = JAW_CHANNELS + LIP_CHANNELS + TONGUE_CHANNELS
    style, rng = shot.style, shot.rng
    poses = []
    for i, s in enumerate(segs):
        if s.silent:
            # drawn here, once per pause, so that jaw, lips and tongue hold the same pose
            pose = {**rest, **CLOSED_POSE} if _is_pause(s, shot) and rng.random() < style.pause_closed_share else rest
            if s.dur >= style.pause_breath_s * fps and rng.random() < style.pause_breath_share:
                shot.breaths.add(i)
            poses.append(clip_channels({ch: pose.get(ch, 0.0) for ch in mouth}))
            continue
        if s.vowel:
            own = vowel_pose[i]
            pose = {ch: own.get(ch, 0.0) for ch in mouth}
            pose["tongue_tip_up"] = pose.get("tongue_tip_up", 0.0) - 0.05
        else:
            own = VISEMES[s.base]
            context = _context(segs, vowel_pose, i)
            dom_jaw, dom_lips = DOMINANCE[s.base]
            pose = {}
            for ch in mouth:
                mine = own.get(ch, 0.0)
                mine *= (
                    jaw_amp
                    if ch == "jaw_open" and s.base not in BILABIALS
                    else (1.0 if ch in TONGUE_CHANNELS or ch == "lips_close" else artic)
                )
                if ch in TONGUE_CHANNELS:
                    pose[ch] = mine  # the tongue does its own thing on every consonant
                    continue
                dom = dom_jaw if ch in JAW_CHANNELS else dom_lips
                if s.base in BILABIALS and ch != "lips_close" and ch not in JAW_CHANNELS:
                    dom = 0.5 if ch != "lips_wide" else 0.7  # closed lips keep some of the vowel's rounding
                pose[ch] = dom * mine + (1.0 - dom) * context.get(ch, 0.0)
        for ch, v in speech_offset.items():
            if s.base in BILABIALS and ch in ("lips_close", "jaw_open"):
                continue
            pose[ch] = pose.get(ch, 0.0) + v
        poses.append(clip_channels(pose))
    return poses


def _context(segs: list[Segment], vowel_pose: dict[int, dict[str, float]], i: int) -> dict[str, float]:
    """The vowel shape around consonant ``i``: mostly the next vowel of the phrase, some of the last."""
    nxt = prv = None
    for j in range(i + 1, len(segs)):
        if segs[j].silent:
            break
        if segs[j].vowel:
            nxt = vowel_pose[j]
            break
    for j in range(i - 1, -1, -1):
        if segs[j].silent:
            break
        if segs[j].vowel:
            prv = vowel_pose[j]
            break
    parts = [(p, w) for p, w in ((nxt, 0.7), (prv, 0.3)) if p is not None]
    if not parts:
        return {}
    total = sum(w for _, w in parts)
    channels = {ch for p, _ in parts for ch in p}
    return {ch: sum(p.get(ch, 0.0) * w for p, w in parts) / total for ch in channels}


def _jitter(values: dict[str, float], shot: Shot) -> dict[str, float]:
    """A hand-set key: the whole shape scaled by 1 +- jitter."""
    return shot.scale_shape(values, 1.0 + float(np.clip(shot.rng.normal(0.0, shot.style.value_jitter), -0.15, 0.15)))


def _inside(seg: Segment, shot: Shot) -> tuple[int, int]:
    """Whole frames inside the segment (the nearest one when it spans none), within the shot."""
    lo, hi = math.ceil(seg.on - 1e-9), math.floor(seg.off + 1e-9)
    if lo > hi:
        lo = hi = round(0.5 * (seg.on + seg.off))
    return max(lo, shot.start), min(hi, shot.end)


def _speech_candidates(track: str, segs: list[Segment], poses: list[dict[str, float]], shot: Shot) -> list[_Cand]:
    style, channels = shot.style, TRACKS[track]
    leads = shot.lips_leads if track == "lips" else shot.jaw_leads
    hold_frames = max(5.0, style.hold_seconds * shot.fps)
    cands: list[_Cand] = []
    for i, s in enumerate(segs):
        values = {ch: poses[i][ch] for ch in channels}
        lead = leads[i]
        pref = round(s.on - lead)
        if s.silent:
            cands.extend(_pause_candidates(i, segs, values, leads, shot))
            continue
        if s.base in BILABIALS and track != "tongue":
            lo, hi = _inside(s, shot)
            closed = dict(values)
            cands.append(_Cand(min(max(pref, lo), hi), lo, hi, 1000, closed, "bilabial", i, holdable=True, lead=lead))
            continue
        window = (math.floor(s.on) - 4, max(math.floor(s.on) - 4, math.ceil(s.off) - 1))
        if track == "tongue":
            if s.base in TIP_UP and s.dur >= style.tongue_merge_frames:
                cands.append(_Cand(pref, *window, 70 + min(s.dur, 8), _jitter(values, shot), "speech", i, lead=lead))
                # and back down on the next phone that does not need the tip up, however short
                j = next((j for j in range(i + 1, len(segs)) if segs[j].base not in TIP_UP), None)
                if j is not None:
                    down = segs[j]
                    at = round(down.on - leads[j])
                    rest = {ch: poses[j][ch] for ch in channels}
                    cands.append(
                        _Cand(
                            at, math.floor(down.on) - 2, math.ceil(down.off) + 2, 45, rest, "release", j, lead=leads[j]
                        )
                    )
            elif s.base in ("K", "G", "NG") and s.dur >= 3:
                cands.append(_Cand(pref, *window, 25, values, "speech", i, lead=lead))
            continue
        if s.dur < style.merge_frames:
            beside_closure = any(0 <= j < len(segs) and segs[j].base in BILABIALS for j in (i - 1, i + 1))
            if s.vowel and beside_closure:  # the lips part between closures however short the vowel
                lo, hi = _inside(s, shot)
                cands.append(
                    _Cand(min(max(pref, lo - 1), hi), lo - 1, hi + 1, 40, _jitter(values, shot), "speech", i, lead=lead)
                )
            continue  # coarticulated: blended into the nearest key afterwards
        if s.vowel:
            priority = 60 + 10 * (s.stress == 1) + min(s.dur, 10)
            diphthong = s.base in OFFGLIDES and s.dur >= 5
            cands.append(
                _Cand(
                    pref,
                    *window,
                    priority,
                    _jitter(values, shot),
                    "speech",
                    i,
                    holdable=s.dur >= hold_frames and not diphthong,
                    lead=lead,
                )
            )
            if diphthong:
                off_pose = _speech_poses_offglide(s, values, shot, channels)
                at = round(s.on + 0.6 * s.dur - lead)
                cands.append(
                    _Cand(
                        at, at - 1, max(at - 1, math.ceil(s.off) - 1), priority - 15, off_pose, "offglide", i, lead=lead
                    )
                )
            continue
        dom = DOMINANCE[s.base][0 if track == "jaw" else 1]
        if dom < 0.4:
            continue  # a weak consonant on this track: the in-between of its neighbours
        if track == "jaw" and not _strongest_in_cluster(segs, i, style.merge_frames):
            continue  # the jaw closes once per consonant cluster
        priority = (80 if track == "lips" and dom >= 0.9 else 20 + 30 * dom) + min(s.dur, 6)
        cands.append(_Cand(pref, *window, priority, _jitter(values, shot), "speech", i, lead=lead))
    return cands


def _is_pause(seg: Segment, shot: Shot) -> bool:
    return seg.silent and seg.dur >= shot.style.pause_s * shot.fps


def _pause_candidates(
    i: int, segs: list[Segment], values: dict[str, float], leads: list[int], shot: Shot
) -> list[_Cand]:
    """The mouth in silence ``i``: it settles into the silence's pose a few frames after the sound
    stops and, in a pause, holds that pose (a second key) until the next phrase's anticipation."""
    s, style, rng = segs[i], shot.style, shot.rng
    pause = _is_pause(s, shot)
    cands = []
    held_from = shot.start  # the shot's first key holds a lead-in's pose
    if s.on > shot.start and (s.dur >= 3 or s.off >= shot.end):
        lo, hi = style.pause_settle_frames if pause else (1, 3)
        held_from = round(s.on + int(rng.integers(lo, hi + 1)))
        window = (math.floor(s.on), max(math.floor(s.on), math.ceil(s.off) - 1))
        cands.append(_Cand(held_from, *window, priority=55 + min(s.dur, 10), values=values, kind="rest", seg=i))
    if pause and s.off < shot.end and i + 1 < len(segs):
        lo, hi = style.pause_anticipation_frames
        until = round(s.off - leads[i + 1]) - int(rng.integers(lo, hi + 1))
        if until - held_from >= 2:
            held = {ch: v + BREATH_POSE.get(ch, 0.0) for ch, v in values.items()} if i in shot.breaths else values
            cands.append(
                _Cand(until, held_from + 2, until, priority=50, values=clip_channels(held), kind="held", seg=i)
            )
    return cands


def _strongest_in_cluster(segs: list[Segment], i: int, merge: float) -> bool:
    """Whether consonant ``i`` is the one of its cluster (consonants between vowels) that closes
    the jaw most visibly: the most dominant, the longest on a tie, a bilabial always."""
    lo = hi = i
    while lo > 0 and not (segs[lo - 1].vowel or segs[lo - 1].silent):
        lo -= 1
    while hi + 1 < len(segs) and not (segs[hi + 1].vowel or segs[hi + 1].silent):
        hi += 1
    cluster = [j for j in range(lo, hi + 1) if segs[j].dur >= merge or segs[j].base in BILABIALS]
    if any(segs[j].base in BILABIALS for j in cluster):
        return False  # the closure is the cluster's jaw key
    best = max(cluster, key=lambda j: (DOMINANCE[segs[j].base][0], segs[j].dur), default=i)
    return best == i


def _speech_poses_offglide(
    seg: Segment, values: dict[str, float], shot: Shot, channels: tuple[str, ...]
) -> dict[str, float]:
    glide = _vowel_pose(seg, seg.base, shot, shot.fps)
    target = {ch: 0.0 for ch in channels}
    for ch, v in OFFGLIDES[seg.base].items():
        if ch in target:
            scale = glide["jaw_open"] / VISEMES[seg.base]["jaw_open"] if ch == "jaw_open" else shot.blend(ARTICULATION)
            target[ch] = v * scale
    half = shot.scale_shape(values, 0.5)
    out = {
        ch: target[ch] + shot.speech_offset.get(ch, 0.0) if ch in OFFGLIDES[seg.base] else half[ch] for ch in channels
    }
    for ch in ("lips_close", "lip_upper_raise", "lip_lower_down", "jaw_forward", "tongue_tip_up", "tongue_out"):
        if ch in channels:
            out[ch] = values[ch]
    return _jitter(out, shot)


def _boundary(frame: int, segs: list[Segment], poses: list[dict[str, float]], channels: tuple[str, ...]) -> TrackKey:
    """The key on the shot's first or last frame: the shape of whatever is sounding there."""
    index = next(
        (i for i, s in enumerate(segs) if s.on <= frame + 0.5 < s.off), 0 if frame <= segs[0].on else len(segs) - 1
    )
    return TrackKey(frame, {ch: poses[index][ch] for ch in channels}, "boundary")


def _search(pref: int, lo: int, hi: int) -> Iterable[int]:
    yield from (f for f in [pref] if lo <= f <= hi)
    for d in range(1, max(hi - lo, 0) + 2):
        for f in (pref + d, pref - d):
            if lo <= f <= hi:
                yield f


def _need(c: _Cand, k: TrackKey, gap: int, release: int) -> int:
    """Fewest frames between a candidate and a placed key: closures may sit side by side, and a
    closure opens (or is approached) faster than the track's usual spacing."""
    closure = c.kind == "bilabial"
    if closure and k.closure:
        return 1
    return release if closure or k.closure else gap


def _in_order(f: int, c: _Cand, placed: list[tuple[TrackKey, _Cand | None]]) -> bool:
    """Whether a key at ``f`` keeps the order of the phones (an offglide follows its vowel's key)."""
    if c.seg is None:
        return True
    for k, pc in placed:
        if pc is None or pc.seg is None:
            continue
        before = pc.seg < c.seg or (pc.seg == c.seg and c.kind == "offglide" and pc.kind != "offglide")
        after = pc.seg > c.seg or (pc.seg == c.seg and pc.kind == "offglide" and c.kind != "offglide")
        if (before and k.frame >= f) or (after and k.frame <= f):
            return False
    return True


def _place(cands: list[_Cand], fixed: list[TrackKey], gap: int, shot: Shot) -> list[tuple[TrackKey, _Cand | None]]:
    """Greedy key placement: most important first, each at the free frame nearest its preference."""
    placed: list[tuple[TrackKey, _Cand | None]] = [(k, None) for k in fixed]
    release = max(1, gap - 1)  # a closure opens fast: the lips in 1 frame, the jaw in 2
    for c in sorted(cands, key=lambda c: (-c.priority, c.pref)):
        lo, hi = max(c.lo, shot.start), min(c.hi, shot.end)
        if lo > hi:
            continue
        closure = c.kind == "bilabial"
        if closure and any(k.closure and lo <= k.frame <= hi for k, _ in placed):
            continue  # one closure held over two bilabials
        frames = (f for f in _search(c.pref, lo, hi) if _in_order(f, c, placed))
        spot = next((f for f in frames if all(abs(f - k.frame) >= _need(c, k, gap, release) for k, _ in placed)), None)
        if spot is None:
            if not closure:
                continue
            # A closure always wins: at its preferred frame, over the keys in its way (the shot's
            # first and last keys stay; one on that very frame becomes the closure).
            spot = c.pref
            on_spot = [k for k, _ in placed if k.frame == spot]
            if on_spot:
                on_spot[0].values, on_spot[0].kind = dict(c.values), "bilabial"
            placed = [
                (k, pc)
                for k, pc in placed
                if k.kind == "boundary" or k.frame == spot or abs(k.frame - spot) >= _need(c, k, gap, release)
            ]
            if on_spot:
                continue
        placed.append((TrackKey(spot, dict(c.values), c.kind), c))
    placed.sort(key=lambda kc: kc[0].frame)
    return placed


def speech_track(track: str, segs: list[Segment], poses: list[dict[str, float]], shot: Shot) -> list[TrackKey]:
    style, channels = shot.style, TRACKS[track]
    gap = {"jaw": style.jaw_key_gap, "lips": style.lips_key_gap, "tongue": style.tongue_key_gap}[track]
    fixed = [_boundary(shot.start, segs, poses, channels), _boundary(shot.end, segs, poses, channels)]
    placed = _place(_speech_candidates(track, segs, poses, shot), fixed, gap, shot)
    keys = [k for k, _ in placed]
    frames = [k.frame for k in keys]
    extra: list[TrackKey] = []
    for index, (key, cand) in enumerate(placed):
        if cand is None or not cand.holdable or cand.seg is None:
            continue
        seg = segs[cand.seg]
        nxt = frames[index + 1] if index + 1 < len(frames) else shot.end + gap
        if key.closure:  # hold the closure to the end of a long bilabial
            h = min(math.floor(seg.off + 1e-9), shot.end - 1, nxt - 1)
            if h - key.frame >= 2:
                key.hold_start = True
                extra.append(TrackKey(h, dict(key.values), "bilabial", hold_end=True))
            continue
        h = round(seg.off - cand.lead) - int(shot.rng.integers(0, 2))
        h = min(h, nxt - gap, shot.end - 1)
        if h - key.frame >= 3:
            settle = 1.0 - float(shot.rng.uniform(*style.hold_settle))
            key.hold_start = True
            extra.append(TrackKey(h, shot.scale_shape(key.values, settle, keep=("lips_close",)), "hold", hold_end=True))
    # a pause's pose is held: flat from where the mouth settles to where it lets go (or the shot ends)
    for a, b in zip(keys[:-1], keys[1:]):
        if (a.kind in ("rest", "boundary") and b.kind == "held") or (a.kind == "rest" and b.frame == shot.end):
            a.hold_start, b.hold_end = True, True
    keys = sorted(keys + extra, key=lambda k: k.frame)
    _blend_merged(track, keys, segs, poses, shot)
    return _hold_until_needed(keys, shot)


def _hold_until_needed(keys: list[TrackKey], shot: Shot) -> list[TrackKey]:
    """No slow drifts on the mouth: a shape far from the next one is held until shortly before it
    (3-4 frames; 2-3 before a closure, which the lips make quickly)."""
    out = [keys[0]]
    for a, b in zip(keys[:-1], keys[1:]):
        far = 6 if b.closure else shot.style.hold_until_frames
        if b.frame - a.frame >= far and not a.hold_start and not b.hold_end and not a.closure:
            move = int(shot.rng.integers(2, 4) if b.closure else shot.rng.integers(3, 5))
            if any(abs(b.values[ch] - a.values[ch]) > 0.02 for ch in a.values):
                a.hold_start = True
                out.append(TrackKey(b.frame - move, dict(a.values), "hold", hold_end=True))
        out.append(b)
    return out


def _blend_merged(
    track: str, keys: list[TrackKey], segs: list[Segment], poses: list[dict[str, float]], shot: Shot
) -> None:
    """Coarticulation of short phones: part of their shape goes into the nearest ordinary key."""
    if track == "tongue":
        return
    frames = np.array([k.frame for k in keys])
    for i, s in enumerate(segs):
        if s.silent or s.base in BILABIALS or s.dur >= shot.style.merge_frames:
            continue
        if not s.vowel and DOMINANCE[s.base][0 if track == "jaw" else 1] < 0.4:
            continue
        centre = 0.5 * (s.on + s.off) - (shot.lips_leads[i] if track == "lips" else shot.jaw_leads[i])
        nearest = int(np.argmin(np.abs(frames - centre)))
        key = keys[nearest]
        if (
            key.closure
            or key.kind in ("boundary", "rest", "held")
            or key.hold_start
            or key.hold_end
            or abs(key.frame - centre) > 3
        ):
            continue
        w = shot.style.merge_blend * s.dur / shot.style.merge_frames
        key.values = clip_channels({ch: (1 - w) * v + w * poses[i][ch] for ch, v in key.values.items()})
