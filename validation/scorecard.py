"""The scorecard: one controller on the standard scenarios, against the passive car and
the built-in controllers (``halfcar-mj score``).

A :class:`Card` is a fixed set of scenarios with fixed seeds: the ISO 8608 classes at two
speeds on the thesis car and the realistic car, the study's events (speed hump, pothole,
cleat) on both cars, and the realistic car's robustness set (:data:`validation.realcar.
ROBUSTNESS`). Every scenario is run with the controller and with the passive car on the
same road and noise; the card gives the controller's ratios to passive (heave, pitch,
seat W_k, seat VDV, tire load, travel), its actuator power, and whether it keeps the
limits (travel 0.05 m, pitch rate 0.2 rad/s, the motors' force) where passive does.

**Ranking.** A card's rank key is ``(misses, score)``, lower first: ``misses`` counts the
scenarios where the controller breaks a limit that the passive car keeps, fails a run, or
misses an event criterion (peak SMA ≤ :data:`PEAK_RATIO` × passive's and stop time ≤
passive's + :data:`STOP_MARGIN_S`); ``score`` is the geometric mean of its RMS heave
ratio over the ISO scenarios. "Never worse than the passive car" comes first, comfort
second: a controller that buys comfort on smooth roads by hitting the stops on rough
ones ranks below one that does not. The built-in controllers' keys come from the
committed leaderboard (:data:`LEADERBOARD`), made by the same code on the same card
(its :meth:`Card.fingerprint` is checked).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from importlib import resources
from typing import Any, Callable

from halfcar_mj import atomic, params as params_mod
from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.metrics import max_travel_of
from halfcar_mj.protocol import MOTORS
from validation import realcar, study
from validation.experiment import as_controller, versions
from validation.report.card import card_figure, card_markdown, leaderboard_markdown
from validation.report.html import page
from validation.tasks import Work
from validation.usercode import UserClass, UserObject

__all__ = ["Card", "Scenario", "CARDS", "MEASURES", "run_row", "run_rows", "submit_runs", "gather", "card_from_rows",
           "rank_key", "rank", "leaderboard", "load_leaderboard", "score_to", "leaderboard_to", "PEAK_RATIO",
           "STOP_MARGIN_S"]

#: The cars of the card: the thesis car and the realistic car, on MuJoCo.
CARD_ENGINES = ("mujoco-physical", realcar.REALISTIC)
#: Event criteria (those of the study's "what holds" section).
PEAK_RATIO, STOP_MARGIN_S = 1.05, 0.01
#: The metrics a card row keeps (Metrics names).
ROW_KEYS = ("rms_sma", "rms_pitch_acc", "rms_acc_driver_seat_wk", "vdv_driver_seat", "rms_tire_load_ratio_front",
            "rms_tire_load_ratio_rear", "mean_actuator_power", "max_sma", "max_pitch_rate", "max_force",
            "stop_fraction_front", "stop_fraction_rear", "rms_sma_lt4hz")
#: What the card compares with passive: its name, and how a row gives it.
MEASURES: dict[str, Callable[[dict], float]] = {
    "heave": lambda r: r["rms_sma"],
    "pitch": lambda r: r["rms_pitch_acc"],
    "seat_wk": lambda r: r["rms_acc_driver_seat_wk"],
    "vdv": lambda r: r["vdv_driver_seat"],
    "tire_load": lambda r: max(r["rms_tire_load_ratio_front"], r["rms_tire_load_ratio_rear"]),
    "travel": lambda r: r["max_travel"],
}
#: Runs per task on a Dask client (a task's overhead paid once for several runs).
RUNS_PER_TASK = 4


@dataclass(frozen=True)
class Scenario:
    """One scenario of a card: a road on a car at a speed, for ``seeds`` seeds.

    Attributes
    ----------
    group : {"iso", "event", "robust"}
    engine : str
        The study engine (``mujoco-physical``: the thesis car; ``mujoco-realistic``).
    road : str
    speed_kmh : float
    duration_s : float
    case : str or None
        The robustness case's label (group ``robust``).
    """

    group: str
    engine: str
    road: str
    speed_kmh: float
    duration_s: float
    case: str | None = None

    @property
    def id(self) -> str:
        """A readable identity, unique within a card."""
        car = "realistic" if self.engine == realcar.REALISTIC else "thesis car"
        if self.group == "robust":
            return f"robust: {self.case}"
        return f"{self.group}: {self.road.split(':')[0] if self.group == 'event' else self.road}, " \
               f"{self.speed_kmh:g} km/h, {car}"


@dataclass(frozen=True, kw_only=True)
class Card:
    """The scenarios of a card (see the module doc).

    Attributes
    ----------
    name : str
    classes : tuple of str
        ISO 8608 classes, run at each of ``speeds_kmh`` on each of :data:`CARD_ENGINES`.
    speeds_kmh : tuple of float
    seeds : int
        Seeds 0 … seeds − 1 of every ISO scenario (road and sensor noise).
    duration_s : float
        Length of an ISO or robustness run [s].
    events : tuple of str
        Names of :data:`validation.realcar.EVENT_ROADS`, at each of ``event_speeds_kmh``
        (seed 0, run over the obstacle and :data:`~validation.realcar.EVENT_SETTLE_S` after).
    event_speeds_kmh : tuple of float
    robustness : tuple of str
        Labels of :data:`validation.realcar.ROBUSTNESS`, on ``robust_road``.
    robust_seeds : int
    robust_road : str
    """

    name: str
    classes: tuple[str, ...]
    speeds_kmh: tuple[float, ...]
    seeds: int
    duration_s: float
    events: tuple[str, ...]
    event_speeds_kmh: tuple[float, ...]
    robustness: tuple[str, ...]
    robust_seeds: int
    robust_road: str = "iso:B"

    def scenarios(self) -> list[Scenario]:
        """The card's scenarios, in the card's order."""
        out = [Scenario("iso", e, f"iso:{c}", v, self.duration_s)
               for e in CARD_ENGINES for c in self.classes for v in self.speeds_kmh]
        for e in CARD_ENGINES:
            wheelbase = realcar.car_of(e, params_mod.named("thesis_code")).wheelbase
            for name in self.events:
                road = realcar.EVENT_ROADS[name]
                out += [Scenario("event", e, road, v, realcar.event_duration(road, v, wheelbase))
                        for v in self.event_speeds_kmh]
        cases = {c.label: c for c in realcar.ROBUSTNESS}
        out += [Scenario("robust", realcar.REALISTIC, self.robust_road, cases[k].speed_kmh, self.duration_s, k)
                for k in self.robustness]
        return out

    def runs(self) -> list[tuple[Scenario, int]]:
        """Every (scenario, seed) of the card."""
        seeds = {"iso": self.seeds, "event": 1, "robust": self.robust_seeds}
        return [(s, k) for s in self.scenarios() for k in range(seeds[s.group])]

    def fingerprint(self) -> str:
        """A hash of everything that defines the card's runs (its fields, the event roads
        and the robustness cases): cards with equal fingerprints are comparable."""
        text = json.dumps({"card": dataclasses.asdict(self), "events": realcar.EVENT_ROADS,
                           "robustness": [dataclasses.asdict(c) for c in realcar.ROBUSTNESS]}, sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:16]


#: The full card (``halfcar-mj score``) and the quick one (``--quick``, ≤ 60 s on 2 cores).
CARDS: dict[str, Card] = {
    "full": Card(name="full", classes=tuple("ABCDEF"), speeds_kmh=(40.0, 80.0), seeds=2, duration_s=20.0,
                 events=tuple(realcar.EVENT_ROADS), event_speeds_kmh=realcar.EVENT_SPEEDS_KMH,
                 robustness=tuple(c.label for c in realcar.ROBUSTNESS), robust_seeds=2),
    "quick": Card(name="quick", classes=("B", "D", "F"), speeds_kmh=(40.0, 80.0), seeds=1, duration_s=5.0,
                  events=("speed hump", "pothole"), event_speeds_kmh=(40.0,),
                  robustness=("sprung mass +20 %", "latency 5 ms", "sensor noise × 2"), robust_seeds=1),
}


# ------------------------------------------------------------------------ runs
def run_row(controller: Any, scenario: Scenario, seed: int) -> dict:
    """One run of a card: its metrics (:data:`ROW_KEYS`, ``max_travel``, ``stop_time_s``)
    and the limits it missed, or why it failed."""
    sc = scenario
    head = {"scenario": sc.id, "seed": seed}
    try:
        return _run_row(controller, sc, seed, head)
    except Exception as exc:
        # A user's tick that raises is that run's failure, on the card (a miss), not a crash
        # of the whole card; an exception from a built-in controller is a bug, raised.
        if not isinstance(as_controller(controller), (UserClass, UserObject)):
            raise
        return {**head, "ok": False, "error": f"{type(exc).__name__} raised by the controller: {exc}"}


def _run_row(controller: Any, sc: Scenario, seed: int, head: dict) -> dict:
    if sc.group == "robust":
        case = next(c for c in realcar.ROBUSTNESS if c.label == sc.case)
        r = realcar.perturbed_run(controller, case, sc.road, seed, sc.duration_s, keys=ROW_KEYS)
        force_max = case.car().total_force_max
    else:
        r = study.run_one(controller, sc.engine, sc.road, seed, sc.duration_s, speed_kmh=sc.speed_kmh).summary
        force_max = MOTORS * r["motor_force_max"]
        if r["ok"]:
            r["max_travel"] = max_travel_of(r)
    if not r["ok"]:
        return {**head, "ok": False, "error": r["error"]}
    row = {**head, "ok": True, **{k: r[k] for k in ROW_KEYS}, "max_travel": r["max_travel"],
           "stop_time_s": sc.duration_s * max(r["stop_fraction_front"], r["stop_fraction_rear"])}
    row["missed"] = THESIS_LIMITS.missed(travel_m=row["max_travel"], pitch_rate_rad_s=row["max_pitch_rate"],
                                         force_n=row["max_force"], force_max_n=force_max)
    return row


def run_rows(controller: Any, items: list[tuple[Scenario, int]]) -> list[dict]:
    """:func:`run_row` of several (scenario, seed): one task."""
    return [run_row(controller, s, k) for s, k in items]


def submit_runs(work: Work, controller: Any, card: Card) -> list:
    """The card's runs of ``controller``, submitted to ``work`` a few to a task."""
    items = card.runs()
    return [work.submit(run_rows, controller, items[i: i + RUNS_PER_TASK])
            for i in range(0, len(items), RUNS_PER_TASK)]


def gather(pending: list, progress: Callable[[int], None] = lambda n: None) -> list[dict]:
    """The rows of :func:`submit_runs`' tasks, in order; ``progress(n)`` as they come."""
    out = []
    for p in pending:
        rows = p.result()
        out += rows
        progress(len(rows))
    return out


# ------------------------------------------------------------------- the card
def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def _geo(values: list[float | None]) -> float | None:
    v = [x for x in values if x is not None and x > 0]
    return math.exp(sum(math.log(x) for x in v) / len(v)) if v and len(v) == len(values) else None


def _scenario_entry(sc: Scenario, mine: list[dict], base: list[dict]) -> dict:
    ok, pok = [r for r in mine if r["ok"]], [r for r in base if r["ok"]]
    entry: dict[str, Any] = {"id": sc.id, "group": sc.group, "engine": sc.engine, "road": sc.road,
                             "speed_kmh": sc.speed_kmh, "case": sc.case, "runs": len(mine),
                             "failed": len(mine) - len(ok), "passive_failed": len(base) - len(pok)}
    entry["errors"] = sorted({r["error"] for r in mine if not r["ok"]})
    ratios = {}
    for m, f in MEASURES.items():
        a, p = _mean([f(r) for r in ok]), _mean([f(r) for r in pok])
        ratios[m] = a / p if a is not None and p and len(ok) == len(mine) else None
    entry["ratio"] = ratios
    entry["power_w"] = _mean([r["mean_actuator_power"] for r in ok])
    entry["missed"] = sorted({x for r in ok for x in r["missed"]})
    entry["passive_missed"] = sorted({x for r in pok for x in r["missed"]})
    # A limit counts against the controller where the passive car keeps it.
    new = [x for x in entry["missed"] if x not in entry["passive_missed"]]
    entry["limits_met"] = not entry["missed"] and not entry["failed"]
    entry["worse_than_passive"] = bool(new) or entry["failed"] > entry["passive_failed"]
    if sc.group == "event" and ok and pok:
        peak = max(r["max_sma"] for r in ok) / max(r["max_sma"] for r in pok)
        stop = max(r["stop_time_s"] for r in ok) - max(r["stop_time_s"] for r in pok)
        entry.update(peak_ratio=peak, stop_excess_s=stop)
        entry["worse_than_passive"] |= peak > PEAK_RATIO or stop > STOP_MARGIN_S
    return entry


def card_from_rows(card: Card, controller: str, source: str, rows: list[dict], passive: list[dict], *,
                   versions: dict[str, str]) -> dict:
    """The card (``card.json``'s content, docs/formats.md) from a controller's rows and
    passive's, both in :meth:`Card.runs` order."""
    items = card.runs()
    by: dict[str, tuple[list, list]] = {}
    for (sc, _), r, p in zip(items, rows, passive, strict=True):
        by.setdefault(sc.id, (sc, [], []))
        by[sc.id][1].append(r)
        by[sc.id][2].append(p)
    scenarios = [_scenario_entry(sc, mine, base) for sc, mine, base in by.values()]

    def of(group):
        return [s for s in scenarios if s["group"] == group]

    iso, ev, rob = of("iso"), of("event"), of("robust")
    summary: dict[str, Any] = {
        "score": _geo([s["ratio"]["heave"] for s in iso]),
        "misses": sum(s["worse_than_passive"] for s in scenarios),
        "scenarios": len(scenarios),
        "iso": {m: _geo([s["ratio"][m] for s in iso]) for m in MEASURES},
        "iso_by_car": {e: _geo([s["ratio"]["heave"] for s in iso if s["engine"] == e]) for e in CARD_ENGINES},
        "iso_worst_heave": max((s["ratio"]["heave"] for s in iso if s["ratio"]["heave"] is not None), default=None),
        "iso_limits_met": sum(s["limits_met"] for s in iso),
        "iso_passive_limits_met": sum(not s["passive_missed"] and not s["passive_failed"] for s in iso),
        "events_passed": sum(not s["worse_than_passive"] for s in ev),
        "events": len(ev),
        "event_worst_peak": max((s.get("peak_ratio") for s in ev if s.get("peak_ratio") is not None), default=None),
        "robust_worst_heave": max((s["ratio"]["heave"] for s in rob if s["ratio"]["heave"] is not None), default=None),
        "robust_mean_heave": _mean([s["ratio"]["heave"] for s in rob if s["ratio"]["heave"] is not None]),
        "failed_runs": sum(s["failed"] for s in scenarios),
        "mean_power_w": _mean([s["power_w"] for s in scenarios if s["power_w"] is not None]),
    }
    return {"format": "halfcar-mj card 1", "card": card.name, "fingerprint": card.fingerprint(),
            "controller": controller, "source": source, "runs": len(items),
            "criteria": {"peak_ratio": PEAK_RATIO, "stop_margin_s": STOP_MARGIN_S, "travel_m": THESIS_LIMITS.travel_m,
                         "pitch_rate_rad_s": THESIS_LIMITS.pitch_rate_rad_s},
            "summary": summary,
            "scenarios": scenarios, "versions": versions}


def rank_key(c: dict) -> tuple[int, float]:
    """A card's rank key (module doc): misses first, then the score (None last)."""
    s = c["summary"]
    return (s["misses"], s["score"] if s["score"] is not None else math.inf)


def rank(card: dict, board: dict | None) -> dict | None:
    """Where ``card`` stands among the leaderboard's built-in controllers on the same card:
    ``{"rank": r, "of": n, "above": name or None, "below": name or None}``, or None where the
    leaderboard has no entries for this card (another fingerprint)."""
    entries = (board or {}).get("cards", {}).get(card["card"])
    if not entries or entries["fingerprint"] != card["fingerprint"]:
        return None
    others = [e for e in entries["entries"] if e["controller"] != card["controller"]]
    key = rank_key(card)
    ahead = [e for e in others if rank_key(e) < key]
    behind = [e for e in others if rank_key(e) >= key]
    return {"rank": len(ahead) + 1, "of": len(others) + 1,
            "above": ahead[-1]["controller"] if ahead else None, "below": behind[0]["controller"] if behind else None,
            "board": [(e["controller"], *rank_key(e)) for e in sorted(others, key=rank_key)]}


# ------------------------------------------------------------------ leaderboard
#: The committed leaderboard (``halfcar-mj leaderboard``), package data.
LEADERBOARD = "leaderboard.json"


def load_leaderboard() -> dict | None:
    """The committed leaderboard's content, or None where the package has none."""
    f = resources.files("validation") / LEADERBOARD
    return json.loads(f.read_text()) if f.is_file() else None


def leaderboard(card: Card, controllers: list[str], work: Work, *, versions: dict[str, str],
                progress: Callable[[int], None] = lambda n: None, sources: dict[str, str]) -> dict:
    """Every controller of ``controllers`` on ``card`` (passive's runs shared), ranked: the
    card's fingerprint and an entry (controller, source, summary) per controller."""
    passive = submit_runs(work, "passive", card)
    pending = {c: submit_runs(work, c, card) for c in controllers if c != "passive"}
    base = gather(passive, progress)
    cards = [card_from_rows(card, "passive", sources["passive"], base, base, versions=versions)]
    for c, p in pending.items():
        cards.append(card_from_rows(card, c, sources[c], gather(p, progress), base, versions=versions))
    cards.sort(key=rank_key)
    return {"fingerprint": card.fingerprint(),
            "entries": [{"controller": c["controller"], "source": c["source"], "summary": c["summary"]} for c in cards]}


# ------------------------------------------------------------------- commands
#: What ``halfcar-mj score`` writes into its directory.
CARD_FILES = ("card.json", "card.md", "card.html", "card.png")
#: What ``halfcar-mj leaderboard`` writes into its directory.
LEADERBOARD_FILES = (LEADERBOARD, "leaderboard.md")


def _json(data: Any) -> str:
    return json.dumps(study.json_safe(data), indent=1, ensure_ascii=False) + "\n"


def score_to(out_dir: str, controller: str, *, card: Card, client: Any = None, progress: bool = True) -> dict:
    """``halfcar-mj score``: ``controller`` and the passive car on ``card``, the card
    written into ``out_dir`` (:data:`CARD_FILES`, whole or not at all); returns the card."""
    spec = as_controller(controller)  # a bad name is refused before any run
    atomic.check_output_dir(out_dir, expected=CARD_FILES)
    work = Work(client)
    n = len(card.runs())
    with atomic.staged_dir(out_dir, expected=CARD_FILES) as tmp:
        with study.progress_bar(2 * n, f"score {card.name}", on=progress) as bar:
            mine = submit_runs(work, controller, card)
            base = submit_runs(work, "passive", card)
            rows, passive = gather(mine, bar.update), gather(base, bar.update)
        c = card_from_rows(card, controller, spec.source, rows, passive, versions=versions())
        r = rank(c, load_leaderboard())
        c["rank"] = r
        (tmp / "card.json").write_text(_json(c))
        card_figure(c, r, tmp / "card.png")
        text = card_markdown(c, r)
        (tmp / "card.md").write_text(text)
        (tmp / "card.html").write_text(page(text, title=f"Scorecard: {controller}"))
    return c


def leaderboard_to(out_dir: str, controllers: list[str], *, cards: list[Card], client: Any = None,
                   progress: bool = True) -> dict:
    """``halfcar-mj leaderboard``: every controller on each of ``cards``, ranked, written
    into ``out_dir`` (:data:`LEADERBOARD_FILES`)."""
    sources = {c: as_controller(c).source for c in controllers}
    atomic.check_output_dir(out_dir, expected=LEADERBOARD_FILES)
    work = Work(client)
    v = versions()
    with atomic.staged_dir(out_dir, expected=LEADERBOARD_FILES) as tmp:
        total = sum(len(k.runs()) for k in cards) * len(set(controllers) | {"passive"})
        with study.progress_bar(total, "leaderboard", on=progress) as bar:
            board = {"format": "halfcar-mj leaderboard 1", "versions": v,
                     "cards": {k.name: leaderboard(k, controllers, work, versions=v, progress=bar.update,
                                                   sources=sources) for k in cards}}
        (tmp / LEADERBOARD).write_text(_json(board))
        (tmp / "leaderboard.md").write_text(leaderboard_markdown(board))
    return board
