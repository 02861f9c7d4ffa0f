"""Robot trials in simulation: the paper's Table 4 (TP/TN/FP/FN, prediction accuracy).

Each trial is one whole mission in the simulator (``mission/missions/offline.yaml``
or ``online.yaml`` with per-trial overrides), with its own seeded diver set,
placement and target:

- offline: ``parameters.divers`` divers drawn from the divers the pre-trained
  models know, in random order, and a target drawn from all of those divers,
  so in some trials the target is not in the water;
- online: other ANSUR II people; the mission assigns a random target among
  the divers it met (seeded by the trial's mission seed).

As in the paper, every diver the robot checks is one instance: the target
called the target is a TP, another diver called not-the-target a TN, another
diver called the target an FP, the target called not-the-target an FN; the
mission ends a trial at the first diver called the target, or once all known
divers were checked. Prediction accuracy = (TP + TN) / (TP + TN + FP + FN).

Which diver the robot actually looked at comes from the simulator's true
labels (``DRP.track``, recorded with each identity decision) — used here for
scoring only; the mission never decides on it.

Presets (``--preset``, ``simulator.preset``): the water's strangers and
swimmers (people nobody trained on) stand among the divers. Offline the robot
knows how many people are in the water (``parameters.divers`` counts them
all) and checks them until it finds the target; online it trains on the first
``parameters.divers`` people it meets and the others are strangers to its
models. A stranger checked is an instance like any other (called the target:
FP, the worst outcome — the robot would obey the wrong person; otherwise TN),
and the open-set figures say what became of them: rejected as nobody known,
named as a known diver who is not the target, or taken for the target.
Trials that abort (a failsafe: ``max_duration``, link loss) are counted and
scored on the decisions made before the abort; divers given up on (marked
checked without an identity: no usable poses, ``parameters.max_attempts``)
are counted apart — they are no instance.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from perception.errors import InputError

from .ports import GROUND_TRUTH_RECORD

#: Outcome names of one checked diver, in table order.
INSTANCE_KINDS = ("TP", "TN", "FP", "FN")
#: What became of the strangers checked (see :attr:`Instance.open_set`).
OPEN_SET_FATES = ("rejected", "named", "taken_for_target")
#: The shipped missions, by framework.
MISSIONS_DIR = Path(__file__).resolve().parent / "missions"


@dataclass(frozen=True)
class TrialPlan:
    """What one trial puts in the water (before the mission runs).

    Attributes:
        trial: 1-based number.
        seed: the mission seed (placement, motion, sensing noise, random target).
        divers: offline: the model labels of the divers in the water, in the
            order given to the simulator; online: empty (the seed draws them).
        target: offline: the target label; online: None (assigned in the mission).
    """

    trial: int
    seed: int
    divers: tuple[str, ...] = ()
    target: str | None = None
    strangers: int = 0

    def overrides(self, framework: str) -> list[str]:
        """The ``--set`` overrides that make this trial's mission."""
        sets = [f"parameters.seed={self.seed}"]
        if framework == "offline":
            sets += [f"parameters.target={self.target}", "simulator.bodies=models",
                     f"simulator.divers=[{', '.join(self.divers)}]",
                     f"parameters.divers={len(self.divers) + self.strangers}"]
        else:
            sets += ["parameters.target=random", "simulator.bodies=ansur"]
        return sets


@dataclass
class Instance:
    """One diver checked: who it was, what the robot called it."""

    diver: str
    truth: str | None
    label: str | None
    confidence: float
    is_target: bool
    kind: str
    novelty: float | None = None
    stranger: bool = False

    @property
    def open_set(self) -> str | None:
        """A stranger's fate: ``rejected`` (nobody known), ``named`` (a known
        diver, not the target) or ``taken_for_target``; None for a known diver."""
        if not self.stranger:
            return None
        return "taken_for_target" if self.is_target else "rejected" if self.label is None else "named"


@dataclass
class TrialResult:
    """The outcome of one trial."""

    trial: int
    seed: int
    divers: list[str]
    target: str | None
    target_truth: str | None
    target_present: bool
    outcome: str
    reason: str
    duration: float
    instances: list[Instance] = field(default_factory=list)
    given_up: int = 0
    track_switches: int = 0

    @property
    def aborted(self) -> bool:
        return self.outcome == "aborted"

    def count(self, kind: str) -> int:
        return sum(1 for i in self.instances if i.kind == kind)

    def open_set(self, fate: str) -> int:
        return sum(1 for i in self.instances if i.open_set == fate)

    def to_dict(self) -> dict:
        data = asdict(self)
        data.update({k: self.count(k) for k in INSTANCE_KINDS})
        data.update({f"stranger_{k}": self.open_set(k) for k in OPEN_SET_FATES})
        for row, instance in zip(data["instances"], self.instances):
            row["open_set"] = instance.open_set
        data["aborted"] = self.aborted
        return data


def classify(is_target: bool, truth: str | None, target_truth: str | None) -> str:
    """TP / TN / FP / FN of one checked diver (see the module docstring)."""
    if truth is None:
        raise ValueError("the checked diver's true identity is unknown (no DRP track)")
    if is_target:
        return "TP" if truth == target_truth else "FP"
    return "FN" if truth == target_truth else "TN"


def prediction_accuracy(totals: dict[str, int]) -> float | None:
    """(TP + TN) / (TP + TN + FP + FN), None without any instance."""
    n = sum(totals[k] for k in INSTANCE_KINDS)
    return (totals["TP"] + totals["TN"]) / n if n else None


def _a(word: str) -> str:
    """``word`` with its indefinite article: "an offline", "an online"."""
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


def default_mission(framework: str) -> Path:
    return MISSIONS_DIR / f"{framework}.yaml"


def plan_trials(n: int, seed: int, framework: str, pool: Sequence[str] = (),
                divers: int = 3, strangers: int = 0) -> list[TrialPlan]:
    """``n`` trials, a pure function of ``seed``.

    Args:
        pool: offline: the divers the models know (scene and target are drawn
            from it, so a target may be absent from the scene).
        divers: divers in the water per trial (offline).
    """
    plans = []
    for trial in range(1, n + 1):
        rng = np.random.default_rng([seed, trial])
        mission_seed = int(rng.integers(2 ** 31 - 1))
        if framework == "offline":
            scene = tuple(str(x) for x in rng.choice(list(pool), size=divers, replace=False))
            target = str(rng.choice(list(pool)))
            plans.append(TrialPlan(trial, mission_seed, scene, target, strangers))
        else:
            plans.append(TrialPlan(trial, mission_seed))
    return plans


def run_mission(path: Path, overrides: Sequence[str], log_path: Path | None = None):
    """Run one mission to its end in this process: ``(engine, result)``."""
    from .engine import Engine
    from .log import MissionLog
    from .spec import load_mission
    from .wiring import build_parts

    spec = load_mission(path, overrides)
    parts = build_parts(spec)
    try:
        engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception,
                        clock=parts.clock, models=parts.models, trainer=parts.trainer,
                        log=MissionLog(log_path))
        result = engine.run()
    finally:
        parts.close()
    return engine, result


def score_mission(engine, result, plan: TrialPlan, framework: str) -> TrialResult:
    """Score a finished mission's identity decisions against the simulator's truth."""
    from .integration.world import role_of

    log = engine.log
    world = log.of(GROUND_TRUTH_RECORD)
    scene = [d["label"] for d in world[0]["divers"]] if world else list(plan.divers)
    target = engine.ctx.target
    if framework == "online":
        # The robot's names (diver_A, ...) → who it was collecting from at the time.
        met = {r.get("diver"): r.get("track") for r in log.of("note") if r.get("diver")}
        target_truth = met.get(target)
        known = set(met.values())
    else:
        target_truth = target
        known = {label for label in scene if role_of(label) != "stranger"}
    instances = [Instance(d.diver, d.track, d.label, float(d.confidence), bool(d.is_target),
                          classify(d.is_target, d.track, target_truth), d.novelty,
                          stranger=d.track not in known)
                 for d in engine.ctx.decisions]
    given_up = sum(1 for c in engine.ctx.divers_checked if c.unusable)
    return TrialResult(plan.trial, plan.seed, scene, target, target_truth,
                       target_truth in scene, result.outcome, result.reason, float(result.time),
                       instances, given_up, engine.ctx.track_switches)


def run_trials(n: int, seed: int = 0, framework: str = "offline", mission: Path | None = None,
               overrides: Sequence[str] = (), logs_dir: Path | None = None,
               on_trial: Callable[[TrialResult], None] | None = None,
               preset: str | None = None) -> dict:
    """Run ``n`` seeded trials; returns ``{"trials": [...], "prediction_accuracy": x, ...}``.

    Args:
        preset: ``simulator.preset`` of every trial (None: the mission file's).

    Raises:
        InputError: a bad mission file or override.
    """
    from .integration.models import load_subjects
    from .integration.world import preset_name, water_conditions
    from .spec import load_mission

    if preset is not None:
        overrides = [f"simulator.preset={preset}", *overrides]
    path = Path(mission) if mission is not None else default_mission(framework)
    spec = load_mission(path, overrides)
    if spec.framework != framework:
        raise InputError(f"found {_a(spec.framework)} mission, expected {_a(framework)} one "
                         "(--framework)", str(path))
    if spec.perception.backend != "sim":
        raise InputError(f"found {spec.perception.backend!r}, expected sim: trials are scored "
                         "against the simulator's truth", spec.where("perception.backend"))
    pool: list[str] = []
    if framework == "offline":
        subjects = load_subjects(spec.models_path)
        pool = sorted(label for label, e in subjects.items() if e["role"] == "diver")
        if len(pool) < spec.parameters.divers:
            raise InputError(f"found {spec.parameters.divers} divers per trial, expected at most "
                             f"the {len(pool)} divers the models know", spec.where("parameters.divers"))
    water = water_conditions(spec)
    plans = plan_trials(n, seed, framework, pool, spec.parameters.divers,
                        water.strangers + water.swimmers)
    results = []
    for plan in plans:
        log_path = logs_dir / f"trial-{plan.trial:02d}.jsonl" if logs_dir is not None else None
        engine, result = run_mission(path, [*overrides, *plan.overrides(framework)], log_path)
        trial = score_mission(engine, result, plan, framework)
        results.append(trial)
        if on_trial is not None:
            on_trial(trial)
    totals = {k: sum(t.count(k) for t in results) for k in INSTANCE_KINDS}
    open_set = {k: sum(t.open_set(k) for t in results) for k in OPEN_SET_FATES}
    concluded = [t.duration for t in results if not t.aborted]
    return {"framework": framework, "mission": str(path), "seed": seed, "n": n,
            "preset": preset_name(spec), "model": spec.parameters.model,
            "F": spec.parameters.F,
            "trials": [t.to_dict() for t in results], "totals": totals,
            "prediction_accuracy": prediction_accuracy(totals),
            "open_set": {"strangers_checked": sum(open_set.values()), **open_set},
            "aborted": sum(t.aborted for t in results),
            "successes": sum(t.outcome == "success" for t in results),
            "given_up": sum(t.given_up for t in results),
            "track_switches": sum(t.track_switches for t in results),
            "time_to_conclude": {"median": float(np.median(concluded)) if concluded else None,
                                 "max": max(concluded) if concluded else None,
                                 "concluded": len(concluded)}}


def trial_line(trial: TrialResult | dict) -> str:
    """One row of the trials table."""
    t = trial.to_dict() if isinstance(trial, TrialResult) else trial
    cells = "".join(f"{t[k] or '·':>4}" for k in INSTANCE_KINDS)
    scene = " ".join(t["divers"])
    target = t["target"] or "-"
    truth = t.get("target_truth")
    if truth and truth != t["target"]:  # online: the robot's name and who that diver really was
        target += f" = {truth}"
    if not t["target_present"]:
        target += " (absent)"
    strangers = t.get("instances") or ()
    fates = [i["open_set"] for i in strangers if i.get("open_set")]
    extra = f"  strangers: {', '.join(fates)}" if fates else ""
    if t.get("given_up"):
        extra += f"  given up on {t['given_up']}"
    return (f"{t['trial']:>5}  {scene:<44} {target:<{TARGET_WIDTH}}{cells}   {t['outcome']:<8}"
            f"{t['duration']:6.0f} s{extra}")


#: Width of the target column: an online target reads ``diver_A = <ANSUR id>``.
TARGET_WIDTH = 26


def _header() -> str:
    return f"{'trial':>5}  {'divers in the water':<44} {'target':<{TARGET_WIDTH}}" + "".join(
        f"{k:>4}" for k in INSTANCE_KINDS) + "   mission"


def table_head() -> str:
    """The table's column names and rule, printed above the rows (:func:`trial_line`)."""
    return f"{_header()}\n{'-' * len(_header())}"


def format_table(report: dict, *, head: bool = True, rows: bool = True) -> str:
    """The trials as the paper's Table 4, with the sums and the prediction accuracy.

    ``head=False, rows=False``: only what follows the rows (the sums and figures),
    for a terminal that already shows the head and each row as its trial ended."""
    width = len(_header())
    lines = [table_head()] if head else []
    if rows:
        lines += [trial_line(t) for t in report["trials"]]
    totals = report["totals"]
    lines.append("-" * width)
    lines.append(f"{'sum':>5}  {'':<44} {'':<{TARGET_WIDTH}}" + "".join(f"{totals[k]:>4}"
                                                                    for k in INSTANCE_KINDS))
    acc = report["prediction_accuracy"]
    n = sum(totals.values())
    lines.append("prediction accuracy (TP+TN)/(TP+TN+FP+FN) = "
                 + (f"{100 * acc:.2f} % ({totals['TP'] + totals['TN']} of {n} instances)"
                    if acc is not None else "n/a (no diver checked)")
                 + f"; {report['framework']} framework, {report['model']}, F = {report['F']}, "
                 f"seed {report['seed']}, preset {report.get('preset', 'calm')}")
    if "open_set" in report:
        o, c = report["open_set"], report["time_to_conclude"]
        lines.append(f"open set: {o['strangers_checked']} strangers checked — {o['rejected']} "
                     f"rejected as nobody known, {o['named']} named as a known diver, "
                     f"{o['taken_for_target']} taken for the target")
        median = f"{c['median']:.0f} s" if c["median"] is not None else "n/a"
        maximum = f"{c['max']:.0f} s" if c["max"] is not None else "n/a"
        lines.append(f"missions: {report['successes']} found the target, {report['aborted']} "
                     f"failsafe aborts; time to conclude median {median}, max {maximum} "
                     f"({c['concluded']} concluded); {report['given_up']} divers given up on, "
                     f"{report['track_switches']} track switches during collection")
    return "\n".join(lines)


#: Per-seed figures summarised by :func:`over_seeds` (median, min and max over the seeds).
SEED_FIGURES = ("prediction_accuracy", "stranger_taken_for_target", "stranger_rejection_rate",
                "successes", "aborted", "given_up", "median_time_to_conclude")


def seed_figures(report: dict) -> dict:
    """The headline figures of one seed's report (see :data:`SEED_FIGURES`)."""
    o = report["open_set"]
    return {"seed": report["seed"], "prediction_accuracy": report["prediction_accuracy"],
            "stranger_taken_for_target": o["taken_for_target"],
            "stranger_rejection_rate": o["rejected"] / o["strangers_checked"] if o["strangers_checked"] else None,
            "successes": report["successes"], "aborted": report["aborted"], "given_up": report["given_up"],
            "median_time_to_conclude": report["time_to_conclude"]["median"]}


def over_seeds(reports: Sequence[dict]) -> dict:
    """Several seeds' reports of the same trials: ``{"per_seed": [...], "median": {...},
    "min": {...}, "max": {...}}`` over :data:`SEED_FIGURES` (a figure no seed has is None).

    A README figure is the median over seeds, so no claim rests on one lucky seed; the
    strangers taken for the target are also summed, as any one of them is the worst outcome."""
    rows = [seed_figures(r) for r in reports]
    summary: dict = {"per_seed": rows}
    for name, fn in (("median", np.median), ("min", np.min), ("max", np.max)):
        summary[name] = {}
        for key in SEED_FIGURES:
            values = [r[key] for r in rows if r[key] is not None]
            summary[name][key] = float(fn(values)) if values else None
    summary["stranger_taken_for_target_total"] = sum(r["stranger_taken_for_target"] for r in rows)
    return summary


def format_seeds(summary: dict, framework: str, preset: str, n: int) -> str:
    """The medians table of :func:`over_seeds`, one line per seed then the median."""
    def pct(x):
        return f"{100 * x:7.1f} %" if x is not None else "      n/a"

    def sec(x):
        return f"{x:6.0f} s" if x is not None else "     n/a"

    header = (f"{'seed':>6} {'accuracy':>10} {'strangers taken':>16} {'strangers rejected':>19} "
              f"{'found target':>13} {'aborts':>7} {'given up':>9} {'median time':>12}")
    lines = [f"{framework} framework, preset {preset}, {n} trials per seed", header, "-" * len(header)]
    for label, row in [*((str(r["seed"]), r) for r in summary["per_seed"]), ("median", summary["median"])]:
        if label == "median":
            lines.append("-" * len(header))
        taken = row["stranger_taken_for_target"]
        lines.append(f"{label:>6} {pct(row['prediction_accuracy']):>10} {taken:>16g} "
                     f"{pct(row['stranger_rejection_rate']):>19} {row['successes']:>13g} "
                     f"{row['aborted']:>7g} {row['given_up']:>9g} {sec(row['median_time_to_conclude']):>12}")
    lines.append(f"strangers taken for the target, all seeds: {summary['stranger_taken_for_target_total']}")
    return "\n".join(lines)


def write_json(report: dict, path: Path | None) -> None:
    """The report as JSON to ``path`` (``-``: stdout)."""
    text = json.dumps(report, indent=2) + "\n"
    if path is None or str(path) == "-":
        sys.stdout.write(text)
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
