"""The paper's 10 identification models (Table II) by name, and what each is made of.

Names say what a model is::

    <All|Diver>_<KNN|SVM>       on raw 45-d ADRs
    <All|Diver>_NN_<KNN|SVM>    on the 16-d embedding of the same training set
    <All|Diver>_NN              a two-layer softmax net on that embedding

"All" models are trained on divers and swimmers, "Diver" models on divers
only. This table is the one place the names are declared:
:mod:`perception.classifiers` builds the models from it, and a mission file
(which names its model) is checked against it. Standard library only, so
reading a mission imports neither scikit-learn nor torch.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The training sets: divers and swimmers ("All"), divers only ("Diver").
TRAINING_SETS = ("All", "Diver")
#: The classifier heads (each :mod:`perception.classifiers` head class's ``kind``).
HEAD_KINDS = ("knn", "svm", "net")


@dataclass(frozen=True)
class ModelSpec:
    """What one named model is made of."""

    name: str
    training_set: str  #: "All" (divers + swimmers) or "Diver" (divers only)
    embedded: bool  #: on the 16-d embedding (True) or raw ADRs (False)
    head: str  #: "knn", "svm" or "net"


MODEL_SPECS: dict[str, ModelSpec] = {s.name: s for s in (
    ModelSpec("All_KNN", "All", False, "knn"),
    ModelSpec("Diver_KNN", "Diver", False, "knn"),
    ModelSpec("All_SVM", "All", False, "svm"),
    ModelSpec("Diver_SVM", "Diver", False, "svm"),
    ModelSpec("All_NN_KNN", "All", True, "knn"),
    ModelSpec("Diver_NN_KNN", "Diver", True, "knn"),
    ModelSpec("All_NN_SVM", "All", True, "svm"),
    ModelSpec("Diver_NN_SVM", "Diver", True, "svm"),
    ModelSpec("All_NN", "All", True, "net"),
    ModelSpec("Diver_NN", "Diver", True, "net"),
)}
MODEL_NAMES: tuple[str, ...] = tuple(MODEL_SPECS)
"""The 10 models, in the paper's Table II order."""
ONLINE_MODEL_NAMES: tuple[str, ...] = ("Diver_KNN", "Diver_SVM", "All_NN_KNN", "Diver_NN_KNN",
                                       "All_NN_SVM", "Diver_NN_SVM")
"""Table II's Online column: the models re-trained in the water."""
