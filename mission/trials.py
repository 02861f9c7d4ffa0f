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

    def overrides(self, framework: str) -> list[str]:
        """The ``--set`` overrides that make this trial's mission."""
        sets = [f"parameters.seed={self.seed}"]
        if framework == "offline":
            sets += [f"parameters.target={self.target}", "simulator.bodies=models",
                     f"simulator.divers=[{', '.join(self.divers)}]",
                     f"parameters.divers={len(self.divers)}"]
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

    def count(self, kind: str) -> int:
        return sum(1 for i in self.instances if i.kind == kind)

    def to_dict(self) -> dict:
        data = asdict(self)
        data.update({k: self.count(k) for k in INSTANCE_KINDS})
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


def default_mission(framework: str) -> Path:
    return MISSIONS_DIR / f"{framework}.yaml"


def plan_trials(n: int, seed: int, framework: str, pool: Sequence[str] = (),
                divers: int = 3) -> list[TrialPlan]:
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
            plans.append(TrialPlan(trial, mission_seed, scene, target))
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
    log = engine.log
    world = log.of(GROUND_TRUTH_RECORD)
    scene = [d["label"] for d in world[0]["divers"]] if world else list(plan.divers)
    target = engine.ctx.target
    if framework == "online":
        # The robot's names (diver_A, ...) → who it was collecting from at the time.
        met = {r.get("diver"): r.get("track") for r in log.of("note") if r.get("diver")}
        target_truth = met.get(target)
    else:
        target_truth = target
    instances = [Instance(d.diver, d.track, d.label, float(d.confidence), bool(d.is_target),
                          classify(d.is_target, d.track, target_truth), d.novelty)
                 for d in engine.ctx.decisions]
    return TrialResult(plan.trial, plan.seed, scene, target, target_truth,
                       target_truth in scene, result.outcome, result.reason, float(result.time),
                       instances)


def run_trials(n: int, seed: int = 0, framework: str = "offline", mission: Path | None = None,
               overrides: Sequence[str] = (), logs_dir: Path | None = None,
               on_trial: Callable[[TrialResult], None] | None = None) -> dict:
    """Run ``n`` seeded trials; returns ``{"trials": [...], "prediction_accuracy": x, ...}``.

    Raises:
        InputError: a bad mission file or override, a trial whose mission
            aborted (link loss, exception) — its reason is named.
    """
    from .integration.models import load_subjects
    from .spec import load_mission

    path = Path(mission) if mission is not None else default_mission(framework)
    spec = load_mission(path, overrides)
    if spec.framework != framework:
        raise InputError(f"found a {spec.framework} mission, expected a {framework} one "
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
    plans = plan_trials(n, seed, framework, pool, spec.parameters.divers)
    results = []
    for plan in plans:
        log_path = logs_dir / f"trial-{plan.trial:02d}.jsonl" if logs_dir is not None else None
        engine, result = run_mission(path, [*overrides, *plan.overrides(framework)], log_path)
        if result.outcome == "aborted":
            raise InputError(f"trial {plan.trial} aborted: {result.reason}", str(path))
        trial = score_mission(engine, result, plan, framework)
        results.append(trial)
        if on_trial is not None:
            on_trial(trial)
    totals = {k: sum(t.count(k) for t in results) for k in INSTANCE_KINDS}
    return {"framework": framework, "mission": str(path), "seed": seed, "n": n,
            "model": spec.parameters.model, "F": spec.parameters.F,
            "trials": [t.to_dict() for t in results], "totals": totals,
            "prediction_accuracy": prediction_accuracy(totals)}


def trial_line(trial: TrialResult | dict) -> str:
    """One row of the trials table."""
    t = trial.to_dict() if isinstance(trial, TrialResult) else trial
    cells = "".join(f"{t[k] or '·':>4}" for k in INSTANCE_KINDS)
    scene = " ".join(t["divers"])
    target = t["target"] or "-"
    if not t["target_present"]:
        target += " (absent)"
    return f"{t['trial']:>5}  {scene:<34} {target:<20}{cells}   {t['outcome']}"


def format_table(report: dict) -> str:
    """The trials as the paper's Table 4, with the sums and the prediction accuracy."""
    header = f"{'trial':>5}  {'divers in the water':<34} {'target':<20}" + "".join(
        f"{k:>4}" for k in INSTANCE_KINDS) + "   mission"
    lines = [header, "-" * len(header)]
    lines += [trial_line(t) for t in report["trials"]]
    totals = report["totals"]
    lines.append("-" * len(header))
    lines.append(f"{'sum':>5}  {'':<34} {'':<20}" + "".join(f"{totals[k]:>4}"
                                                          for k in INSTANCE_KINDS))
    acc = report["prediction_accuracy"]
    n = sum(totals.values())
    lines.append("prediction accuracy (TP+TN)/(TP+TN+FP+FN) = "
                 + (f"{100 * acc:.2f} % ({totals['TP'] + totals['TN']} of {n} instances)"
                    if acc is not None else "n/a (no diver checked)")
                 + f"; {report['framework']} framework, {report['model']}, F = {report['F']}, "
                 f"seed {report['seed']}")
    return "\n".join(lines)


def write_json(report: dict, path: Path | None) -> None:
    """The report as JSON to ``path`` (``-``: stdout)."""
    text = json.dumps(report, indent=2) + "\n"
    if path is None or str(path) == "-":
        sys.stdout.write(text)
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
