"""Paper parameters: one place, overridable by name from the command line."""

import pytest

from perception.errors import InputError
from perception.params import EmbeddingParams, FilterParams, PaperParams, TrainingSchedule, override


def test_paper_defaults_are_the_papers_numbers():
    p = PaperParams()
    assert (p.filter.hw_min, p.filter.k_th, p.filter.sw_min) == (10, 10, 10)
    assert p.embedding.hidden_dims == (1024, 512, 256) and p.embedding.output_dim == 16
    assert (p.embedding.margin, p.embedding.learning_rate, p.embedding.batch_size,
            p.embedding.epochs) == (0.3, 5e-4, 512, 1000)
    assert p.classifier.knn_k == 5 and p.identify.frames == 50
    paper = TrainingSchedule.paper(p.embedding)
    assert (paper.optimizer, paper.learning_rate, paper.batch_size, paper.epochs) == ("sgd", 5e-4, 512, 1000)


def test_override_changes_only_the_named_fields():
    p = override(PaperParams(), ["filter.hw_min=12", "embedding.margin=0.2", "classifier.knn_k=7",
                                 "embedding.hidden_dims=256,128", "classifier.svm_gamma=0.5"])
    assert p.filter.hw_min == 12.0 and p.filter.k_th == FilterParams().k_th
    assert p.embedding.margin == 0.2 and p.embedding.hidden_dims == (256, 128)
    assert p.embedding.learning_rate == EmbeddingParams().learning_rate
    assert p.classifier.knn_k == 7 and p.classifier.svm_gamma == 0.5
    assert TrainingSchedule.paper(p.embedding).batch_size == 512


@pytest.mark.parametrize("assignment, message", [
    ("hw_min=12", "SECTION.FIELD=VALUE"),
    ("filters.hw_min=12", "unknown section 'filters'"),
    ("filter.hwmin=12", "unknown field 'hwmin'"),
    ("classifier.knn_k=five", "expected an integer"),
    ("filter.hw_min=nan", "expected a finite number"),
])
def test_bad_overrides_name_the_option(assignment, message):
    with pytest.raises(InputError, match=message) as err:
        override(PaperParams(), [assignment])
    assert f"--param {assignment}" in str(err.value)


def test_train_cli_rejects_a_bad_param_with_exit_2(tmp_path, capsys):
    from mission.cli import main

    assert main(["train", "--data", str(tmp_path / "none.csv"), "--out", str(tmp_path / "m"),
                 "--param", "filter.nope=1"]) == 2
    err = capsys.readouterr().err
    assert "--param filter.nope=1" in err and "Traceback" not in err
