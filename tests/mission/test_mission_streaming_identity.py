"""Models that accumulate evidence during DATA_COLLECTION decide from it."""

from __future__ import annotations

import numpy as np

from mission.ports import Identification


class CountingEvidence:
    def __init__(self, models):
        self.models, self.parts = models, []

    def __len__(self):
        return sum(len(p) for p in self.parts)

    def add(self, adrs):
        self.parts.append(np.asarray(adrs))

    def identify(self) -> Identification:
        self.models.evidence_decisions.append(len(self))
        return self.models.inner.identify(np.concatenate(self.parts))


class StreamingModels:
    """Wraps the scripted world's models; records which path decided."""

    def __init__(self, inner):
        self.inner, self.labels = inner, inner.labels
        self.batch_decisions: list[int] = []
        self.evidence_decisions: list[int] = []

    def identify(self, adrs):
        self.batch_decisions.append(len(adrs))
        return self.inner.identify(adrs)

    def evidence(self):
        return CountingEvidence(self)


def _streaming(engine):
    engine.ctx.models = StreamingModels(engine.ctx.models)


def test_identification_decides_from_the_evidence_fed_during_collection(run_mission):
    plain = run_mission("offline", "parameters.target=diver_B", "parameters.F=20")
    run = run_mission("offline", "parameters.target=diver_B", "parameters.F=20", engine_hook=_streaming)
    models = run.engine.ctx.models
    assert run.states == plain.states and run.result.outcome == plain.result.outcome == "success"
    assert models.evidence_decisions == [20, 20]  # two divers checked, F frames each, no more
    assert models.batch_decisions == []
    assert [d.label for d in run.engine.ctx.decisions] == [d.label for d in plain.engine.ctx.decisions]
