"""Association as a declared list of stages, run on the host each frame.

A :class:`Stage` says which tracks take part (confirmed ones, up to an age; tentative ones),
which detections (a score band), its cost (a weighted sum of named cost terms, each a pure
``[T, D]`` function computed in the jitted step), its gates (cost terms whose own thresholds
must admit a pair, eq. 5), the acceptance threshold and the matcher. Stages run in order; each
sees the tracks and detections that the stages before it left. Deep SORT is two stages: its
matching cascade of confirmed tracks on the association cost, then IoU matching of tentative
tracks and of confirmed tracks missed once (:func:`deepsort_stages`).

The rule of a cell: ``a_ij = cost_ij`` where every gate admits the pair (and the classes agree
when ``tracker.class_aware``), else the gating constant K; a pair is admissible iff ``a_ij <=
max_cost``. Deep SORT's matching rule (``tracker.matching="deepsort"``) then sets every
inadmissible cell just above ``max_cost`` before the assignment and rejects it after, so one
good match beats two poor ones; ``"max_matches"`` keeps K there (see
:mod:`mot_jax.tracking.association`).

Exact shortcuts (:meth:`StagePlan.associate`): an admissible cell alone in its row and column of
the union of every stage's admissible cells (of the tracks and detections that stage takes) is
matched whatever the stages, their order, the rule or the rest of the matrix (nothing else can
take its detection, its track wants nothing else, and pairing it beats every assignment
without it); one detection wanted only by several tracks that want only it goes to the
cheapest of the first stage (and age level) that holds one of them. Only what is left goes
through the stages' matchers. ``tests/test_tracker.py`` checks both shortcuts against the full
rules on random matrices for several stage lists.
"""

from __future__ import annotations

import dataclasses
import re
from typing import NamedTuple

import numpy as np

from mot_jax.errors import ConfigError

DETECTION_BANDS = ("high", "low", "all")
TRACK_SETS = ("confirmed", "tentative", "all")
_NO_MATCHES = np.zeros((0, 2), np.int64)


@dataclasses.dataclass(frozen=True)
class Stage:
  """One pass of the association (``--set stages.NAME.FIELD=VALUE``).

  Attributes:
    name: the stage's name in its config (``cascade``, ``iou``, ...).
    enabled: False drops the stage (an ablation).
    tracks: which tracks take part: ``"confirmed"``, ``"tentative"`` or ``"all"``.
    max_since_update: confirmed tracks take part only when last matched at most this many
      frames ago (1 = the previous frame: Deep SORT's second stage); 0 = at any age.
    detections: ``"high"``: scores >= ``tracker.det_score_threshold`` (they start tracks when
      left unmatched); ``"low"``: scores in [``tracker.low_score_threshold``, that threshold),
      which never start tracks (ByteTrack's second pass); ``"all"``: both.
    cost: a weighted sum of cost terms, e.g. ``"iou"``, ``"siamese"``, ``"0.5*iou+0.5*x"``.
    gates: cost terms whose gate thresholds must admit a pair (eq. 5: ``iou`` is ``1 - IoU <
      iou.gate``); empty: none.
    max_cost: accept a pair whose cost is at most this; None: the cost's own bound, the
      weighted sum of its terms' (a term's gate threshold where the stage also gates by it,
      eq. 5's T for the IoU distance, else its acceptance bound, 1 for a distance in [0, 1]).
    matcher: ``"cascade"`` (Deep SORT's, by age up to ``tracker.max_age``), ``"hungarian"``
      (one optimal assignment), or another registered matcher.
  """
  name: str
  enabled: bool = True
  tracks: str = "confirmed"
  max_since_update: int = 0
  detections: str = "high"
  cost: str = "iou"
  gates: tuple[str, ...] = ("iou",)
  max_cost: float | None = None
  matcher: str = "hungarian"

  def __post_init__(self):
    key = f"stages.{self.name}"
    if not isinstance(self.name, str) or not self.name.isidentifier():
      raise ConfigError(f"a stage name must be an identifier, got {self.name!r}")
    if not isinstance(self.max_since_update, int) or isinstance(
        self.max_since_update, bool) or self.max_since_update < 0:
      raise ConfigError(f"{key}.max_since_update must be an int >= 0 (0: any age), got "
                        f"{self.max_since_update!r}")
    if self.detections not in DETECTION_BANDS:
      raise ConfigError(f"{key}.detections must be one of {DETECTION_BANDS}, got "
                        f"{self.detections!r}")
    if self.tracks not in TRACK_SETS:
      raise ConfigError(f"{key}.tracks must be one of {TRACK_SETS}, got {self.tracks!r}")
    parse_cost(self.cost, f"{key}.cost")
    if not all(isinstance(g, str) and g for g in self.gates):
      raise ConfigError(f"{key}.gates must be cost term names, got {self.gates!r}")
    if self.max_cost is not None and not (isinstance(self.max_cost, (int, float)) and
                                          not isinstance(self.max_cost, bool)):
      raise ConfigError(f"{key}.max_cost must be a number or None, got {self.max_cost!r}")

  @property
  def terms(self) -> tuple[str, ...]:
    """Every cost term the stage reads (its cost's, then its gates')."""
    names = [n for n, _ in parse_cost(self.cost)]
    return tuple(dict.fromkeys(names + list(self.gates)))


_TERM = re.compile(r"^\s*(?:([0-9.eE+-]+)\s*\*\s*)?([A-Za-z_]\w*)\s*$")


def parse_cost(text: str, key: str = "cost") -> tuple[tuple[str, float], ...]:
  """``"0.5*iou+0.5*siamese"`` -> (("iou", 0.5), ("siamese", 0.5)); ``"iou"`` -> (("iou", 1.0),)."""
  if not isinstance(text, str) or not text.strip():
    raise ConfigError(f"{key} must be a cost such as 'iou' or '0.5*iou+0.5*siamese', got "
                      f"{text!r}")
  out = []
  for part in text.split("+"):
    m = _TERM.match(part)
    weight = None
    if m:
      try:
        weight = 1.0 if m.group(1) is None else float(m.group(1))
      except ValueError:
        weight = None
    if m is None or weight is None or not weight > 0:
      raise ConfigError(f"{key}: expected terms like 'iou' or '0.5*iou' joined by '+' (weights "
                        f"> 0), got {text!r}")
    if m.group(2) in dict(out):
      raise ConfigError(f"{key}: term {m.group(2)!r} appears twice in {text!r}")
    out.append((m.group(2), weight))
  return tuple(out)


def deepsort_stages(cost: str = "iou", gates: tuple[str, ...] = ("iou",), *,
                    matcher: str = "cascade", recent: int = 1,
                    names: tuple[str, str] = ("cascade", "iou")) -> tuple[Stage, Stage]:
  """Deep SORT's two stages: confirmed tracks by ``matcher`` on ``cost`` behind ``gates``, then
  IoU matching of tentative tracks and of confirmed tracks last matched at most ``recent``
  frames ago (Deep SORT: 1) among those left.

  With ``cost="iou"`` the second stage takes the tentative tracks only (``iou_stages``): a
  confirmed track that the first stage left on the same IoU cost has no admissible detection
  left (an admissible pair of unmatched rows and columns would lower the first stage's
  optimal assignment), so Deep SORT's confirmed rows there can never match.
  """
  if cost == "iou" and gates == ("iou",):
    return iou_stages(matcher=matcher, names=names)
  first, second = names
  return (Stage(first, cost=cost, gates=gates, matcher=matcher),
          Stage(second, tracks="all", max_since_update=recent, cost="iou", gates=("iou",),
                matcher="hungarian"))


def iou_stages(metric: str = "iou", *, matcher: str = "cascade",
               names: tuple[str, str] = ("cascade", "iou")) -> tuple[Stage, Stage]:
  """Confirmed tracks by ``matcher`` on ``metric`` behind its gate, then the tentative tracks
  on the same metric (Deep SORT's two stages on one cost, :func:`deepsort_stages`)."""
  first, second = names
  return (Stage(first, cost=metric, gates=(metric,), matcher=matcher),
          Stage(second, tracks="tentative", cost=metric, gates=(metric,), matcher="hungarian"))


def ocr_stage(name: str = "ocr") -> Stage:
  """OC-SORT's observation-centric recovery (OCR) as a last stage: every track still unmatched
  (confirmed or tentative, at any age up to ``tracker.max_age``) against the high-score
  detections still unmatched, by the IoU of the track's LAST OBSERVED box (the ``iou_last``
  term, :mod:`mot_jax.costs.iou_last`) behind its gate, one optimal assignment."""
  return Stage(name, tracks="all", cost="iou_last", gates=("iou_last",), matcher="hungarian")


class CompiledStage(NamedTuple):
  """A stage ready for the frame loop: block indices into the step's pairwise output."""
  name: str
  confirmed: bool
  max_since_update: int
  tentative: bool  # (the Stage's tracks as two flags)
  band: str
  cost: tuple[tuple[int, float], ...]  # (block, weight)
  gates: tuple[tuple[int, float, bool], ...]  # (block, threshold, strict)
  max_cost: float
  matcher: object  # contracts.Matcher

  @property
  def cell_key(self) -> tuple:
    return (self.cost, self.gates, self.max_cost)


class StagePlan:
  """The stages of one tracker, compiled against the step's pairwise blocks.

  Args:
    stages: the compiled stages, in order.
    gating_constant: K (above every stage's ``max_cost``).
  """

  def __init__(self, stages: tuple[CompiledStage, ...], gating_constant: float):
    if not stages:
      raise ConfigError("the association needs at least one enabled stage")
    self.stages = stages
    self.gating_constant = gating_constant
    self.cheap = all(s.matcher.picks_cheapest for s in stages)
    self.keys = list(dict.fromkeys(s.cell_key for s in stages))
    self.stage_cell = [self.keys.index(s.cell_key) for s in stages]
    self.uses_low = any(s.band != "high" for s in stages)
    self._row_fns = [self._row_fn(s) for s in stages]
    self._no_cols = [None] * len(stages)
    # Union of participation for the shortcut, grouped by (cell rule, band): one pass per group.
    groups: dict = {}
    for i, s in enumerate(stages):
      groups.setdefault((self.stage_cell[i], s.band), []).append(i)
    self.groups = list(groups.items())

  # --------------------------------------------------------------------------- per frame
  def _cells(self, blocks, slots, n, same):
    """Per cell rule: (gated cost [L, n], admissible [L, n]) on the live rows."""
    taken = {}
    out = []
    k = self.gating_constant
    for cost_spec, gate_spec, max_cost in self.keys:
      for b, _ in cost_spec:
        if b not in taken:
          taken[b] = blocks[b].take(slots, axis=0)[:, :n]
      for b, _, _ in gate_spec:
        if b not in taken:
          taken[b] = blocks[b].take(slots, axis=0)[:, :n]
      if len(cost_spec) == 1 and cost_spec[0][1] == 1.0:
        cost = taken[cost_spec[0][0]]
      else:
        cost = sum(w * taken[b] for b, w in cost_spec)
      ok = same
      for b, thr, strict in gate_spec:
        g = taken[b] < thr if strict else taken[b] <= thr
        ok = g if ok is None else ok & g
      gated = cost if ok is None else np.where(ok, cost, k)
      out.append((gated, gated <= max_cost))
    return out

  @staticmethod
  def _row_fn(s: CompiledStage):
    """``(conf [L] bool, tsu [L] int) -> [L] bool``: the live rows stage ``s`` takes (before
    earlier stages' matches), specialised once per stage (the frame loop calls it per frame)."""
    age, depth = s.max_since_update, s.matcher.depth  # 0 / None: no bound
    if s.confirmed and s.tentative:
      if age and depth is not None:
        return lambda conf, tsu: ((tsu <= age) | ~conf) & (tsu <= depth)
      if age:
        return lambda conf, tsu: (tsu <= age) | ~conf
      if depth is not None:
        return lambda conf, tsu: tsu <= depth
      return lambda conf, tsu: np.ones(len(conf), bool)
    if s.confirmed:
      bounds = [b for b in (age or None, depth) if b is not None]
      if bounds:  # both bound the confirmed tracks' age
        limit = min(bounds)
        return lambda conf, tsu: conf & (tsu <= limit)
      return lambda conf, tsu: conf
    if depth is not None:
      return lambda conf, tsu: ~conf & (tsu <= depth)
    return lambda conf, tsu: ~conf

  def _cols(self, num_high: int, n: int):
    """Per stage, [n] bool: the detection columns of its band (None: all of them)."""
    if not self.uses_low:
      return self._no_cols
    if n == num_high:
      return [None if s.band != "low" else np.zeros(n, bool) for s in self.stages]
    high = np.zeros(n, bool)
    high[:num_high] = True
    return [None if s.band == "all" else high if s.band == "high" else ~high
            for s in self.stages]

  def associate(self, blocks, alive, confirmed, time_since_update, num_high: int,
                num_low: int = 0, track_classes=None, det_classes=None, *,
                shortcuts: bool = True):
    """Matches this frame's detections to the live tracks, stage by stage.

    Args:
      blocks: the step's pairwise blocks, each [T, D] (indexed by the compiled stages).
      alive, confirmed: [T] bool; time_since_update: [T] int (after this frame's tick).
      num_high: the detections that may start tracks (the first columns); num_low: the
        low-score ones after them (matched only by stages that take them).
      track_classes, det_classes: [T], [D] int: a detection matches only tracks of its class.
      shortcuts: use the exact shortcuts (False: every stage's matcher on everything; tests).
    Returns:
      (matches [M, 2] (slot, detection), the high-score detections left unmatched, ascending).
    """
    slots = np.flatnonzero(alive)
    n = num_high + num_low if self.uses_low else num_high
    tsu = time_since_update[slots]
    conf = confirmed[slots]
    same = None
    if track_classes is not None:
      same = track_classes[slots][:, None] == det_classes[None, :n]
    cells = self._cells(blocks, slots, n, same)
    rows = [fn(conf, tsu) for fn in self._row_fns]
    cols = self._cols(num_high, n)
    sure = _NO_MATCHES
    live_rows = dets = None
    if shortcuts:
      union = None
      for (cell, _), members in self.groups:
        part = rows[members[0]]
        for i in members[1:]:
          part = part | rows[i]
        adm = cells[cell][1] & part[:, None]
        c = cols[members[0]]
        if c is not None:
          adm &= c
        union = adm if union is None else union | adm
      r, c = np.nonzero(union)
      rl, cl = r.tolist(), c.tolist()  # a few dozen ints: Python sets beat NumPy calls here
      taken = set(cl)
      if len(set(rl)) == len(rl) and len(taken) == len(cl):
        free = [j for j in range(num_high) if j not in taken]
        return _pairs(slots[r], c), np.array(free, np.int64)
      alone = ((np.bincount(r, minlength=len(slots))[r] == 1)
               & (np.bincount(c, minlength=n)[c] == 1))
      sure = _pairs(r[alone], c[alone])
      rest = ~alone
      rr, rc = r[rest], c[rest]
      if self.cheap and (rc == rc[0]).all():
        winner = self._star(rr, int(rc[0]), cells, rows, cols, tsu)
        matches = sure if winner is None else np.concatenate([sure, [[winner, rc[0]]]])
        return _finish(matches, slots, num_high)
      live_rows, dets = _members(rr, len(slots)), _members(rc, n)
    if live_rows is None:
      live_rows, dets = np.arange(len(slots)), np.arange(n)
    matched_rows = np.zeros(len(slots), bool)
    matched_dets = np.zeros(n, bool)
    found = [sure]
    for s, cell, srows, scols in zip(self.stages, self.stage_cell, rows, cols):
      take = srows[live_rows] & ~matched_rows[live_rows]
      # Deep SORT's order: tentative tracks first, then confirmed ones (its iou candidates).
      cand = live_rows[take]
      if s.tentative and s.confirmed:
        tent = ~conf[cand]
        cand = np.concatenate([cand[tent], cand[~tent]])
      dmask = ~matched_dets[dets]
      if scols is not None:
        dmask &= scols[dets]
      dcand = dets[dmask]
      if not len(cand) or not len(dcand):
        continue
      m, _, _ = s.matcher.fn(cells[cell][0], s.max_cost, cand, dcand, tsu)
      if len(m):
        matched_rows[m[:, 0]] = True
        matched_dets[m[:, 1]] = True
        found.append(m)
    return _finish(np.concatenate(found), slots, num_high)

  def _star(self, rows_in, det, cells, rows, cols, tsu):
    """The track that the stages give detection ``det`` when only ``rows_in`` want it and each
    of them wants nothing else: the cheapest of the first stage (and, for a matcher by age,
    its first level) that takes one of them; ties to the lower row as the solver breaks them."""
    for s, cell, srows, scols in zip(self.stages, self.stage_cell, rows, cols):
      if scols is not None and not scols[det]:
        continue
      gated, adm = cells[cell]
      cand = rows_in[srows[rows_in] & adm[rows_in, det]]
      if s.matcher.by_age and len(cand):
        age = tsu[cand]
        cand = cand[age == age.min()]
      if len(cand):
        return int(cand[np.argmin(gated[cand, det])])
    return None


def _pairs(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
  """[M, 2] int64 (row, col) pairs (``np.stack`` costs several times more per call)."""
  out = np.empty((len(rows), 2), np.int64)
  out[:, 0] = rows
  out[:, 1] = cols
  return out


def _members(idx: np.ndarray, n: int) -> np.ndarray:
  """The sorted distinct values of idx, all in [0, n) (``np.unique`` sorts, several times
  slower)."""
  mask = np.zeros(n, bool)
  mask[idx] = True
  return np.flatnonzero(mask)


def _finish(matches: np.ndarray, slots: np.ndarray, num_high: int):
  """(matches with rows mapped to slots, the unmatched high-score detections ascending)."""
  free = np.ones(num_high, bool)
  high = matches[:, 1] < num_high
  free[matches[high, 1]] = False
  matches[:, 0] = slots[matches[:, 0]]
  return matches, np.flatnonzero(free)


def _bound(term, gates: bool) -> float:
  """The largest acceptable cost of ``term`` in a stage (gating by it when ``gates``)."""
  if gates and term.gate is not None and term.gate_fn is None:
    return float(term.gate)
  return float(term.accept)


def compile_stages(stages, costs, matchers, cfg):
  """Compiles the enabled ``stages`` against their cost terms and matchers.

  Args:
    stages: the enabled stages, in order.
    costs: term name -> :class:`~mot_jax.contracts.CostTerm` (every term they name).
    matchers: matcher name -> :class:`~mot_jax.contracts.Matcher`.
    cfg: the :class:`~mot_jax.tracking.tracker.TrackerConfig` (thresholds, K).
  Returns:
    (:class:`StagePlan`, the pairwise blocks the step computes: ((term name, term, gate?),
    ...), each term's value once, and its gate value where it differs, ``CostTerm.gate_fn``).
  """
  blocks, index = [], {}

  def block(name, gate):
    term = costs[name]
    key = (name, gate and term.gate_fn is not None)
    if key not in index:
      index[key] = len(blocks)
      blocks.append((name, term, key[1]))
    return index[key]

  compiled = []
  for st in stages:
    if st.detections != "high" and not cfg.low_score_threshold < cfg.det_score_threshold:
      raise ConfigError(f"stages.{st.name} takes {st.detections!r} detections: "
                        f"tracker.low_score_threshold ({cfg.low_score_threshold}) must be below "
                        f"tracker.det_score_threshold ({cfg.det_score_threshold})")
    spec = parse_cost(st.cost, f"stages.{st.name}.cost")
    cost = tuple((block(n, False), w) for n, w in spec)
    gates = []
    for g in st.gates:
      term = costs[g]
      if term.gate is None:
        raise ConfigError(f"stages.{st.name}.gates: the {g} cost term has no gate threshold")
      gates.append((block(g, True), float(term.gate), term.strict))
    bound = st.max_cost
    if bound is None:
      bound = sum(w * _bound(costs[n], n in st.gates) for n, w in spec)
    if not bound < cfg.gating_constant:
      raise ConfigError(f"stages.{st.name}: the acceptance threshold ({bound}) must be below "
                        f"tracker.gating_constant ({cfg.gating_constant})")
    compiled.append(CompiledStage(st.name, st.tracks != "tentative", st.max_since_update,
                                  st.tracks != "confirmed", st.detections, cost,
                                  tuple(gates), float(bound),
                                  matchers[st.matcher]))
  return StagePlan(tuple(compiled), cfg.gating_constant), tuple(blocks)
