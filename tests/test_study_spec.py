import re
from pathlib import Path

import pytest

from cartpos.cli.main import main
from cartpos.learn.train_config import TrainConfig
from cartpos.study.spec import StudyError, builtin_studies, load_study, study_from_dict

GOOD = """
name = "t"
seeds = "0:4"
[base]
samples = 2
[grid]
integrator = ["paper-code", "euler"]
[[arm]]
name = "R1"
reward = "R1"
[[arm]]
name = "R3"
reward = "sparse"
dt = 0.1
exit_within = 20
"""


def _expr_supported() -> bool:
    from cartpos.rewards import get_reward

    try:
        get_reward("expr:x")
    except ValueError:
        return False
    return True


def test_good_file_expands_arms_and_grid(tmp_path):
    f = tmp_path / "t.toml"
    f.write_text(GOOD)
    s = load_study(f)
    assert s.arms == ("R1 · paper-code", "R1 · euler", "R3 · paper-code", "R3 · euler")
    assert s.n_runs == 16 and list(s.seeds) == [0, 1, 2, 3]
    c = s.find("R3", integrator="euler")
    assert c.config == TrainConfig(reward="sparse", integrator="euler", dt=0.1, samples=2)
    assert c.exit_within == 20 and s.find("R1", integrator="euler").exit_within == 50
    assert c.config_id == c.config.record_id() and c.run_config(3).seed == 3
    assert len({x.config_id for x in s.cells}) == 4
    assert load_study(f, seeds=range(5, 7)).seeds == range(5, 7)


def test_strata_make_cells_of_one_arm():
    s = study_from_dict({"name": "s", "seeds": "0:2", "strata": ["integrator"],
                         "grid": {"integrator": ["euler", "exact"], "lr": [0.1, 0.2]}})
    assert s.arms == ("lr=0.1", "lr=0.2")
    assert [c.stratum for c in s.arm_cells("lr=0.1")] == ["euler", "exact"]


def test_voltage_sets_and_expression_key():
    s = study_from_dict({"name": "v", "seeds": "0:1",
                         "grid": {"voltages": ["step:2.5", [-1, 0, 1]]}})
    assert [c.config.voltages for c in s.cells] == [(-5.0, -2.5, 0.0, 2.5, 5.0),
                                                    (-1.0, 0.0, 1.0)]
    assert s.arms == ("voltages=-5:5:2.5", "voltages=-1,0,1")  # an even grid as LO:HI:STEP
    if _expr_supported():
        s = study_from_dict({"name": "e", "seeds": "0:1",
                             "arm": [{"name": "A", "reward_expr": "-(x_next - r)**2"}]})
        assert s.cells[0].config.reward == "expr:-(x_next - r) ** 2"  # canonical form


def test_builtin_studies_load():
    shipped = builtin_studies()
    assert set(shipped) >= {"paper", "reward-shaping", "hyperparameters"}
    paper = load_study("paper")
    assert paper.n_runs == 9000 and len(paper.arms) == 9
    hyper = load_study("hyperparameters")
    assert len(hyper.arms) == 27 and hyper.arms[0] == "lr=0.02 · gamma=0.5 · n_train=10000"
    # a checkout's studies/ is the package's folder
    checkout = Path(__file__).resolve().parents[1] / "studies" / "paper.toml"
    assert load_study(checkout).cells == paper.cells
    if _expr_supported():
        shaping = load_study("reward-shaping")
        assert shaping.strata_keys == ("integrator",) and len(shaping.arms) == 9
        assert shaping.find("R3 binned", integrator="euler").config.state == "bins:0.5,1"


BAD = [
    ('name = "t"\nseeds = "0:4"\nfoo = 1\n', "unknown key 'foo'"),
    ('name = "t"\nseeds = "0:4"\n[base]\nlearning_rate = 0.1\n', "unknown key 'learning_rate'"),
    ('name = "t"\nseeds = "0:4"\n[base]\nlr = "fast"\n', "lr must be a number, got 'fast'"),
    ('name = "t"\nseeds = "0:4"\n[base]\nsamples = 2.5\n', "samples must be an integer"),
    ('name = "t"\nseeds = "0:4"\n[grid]\nlr = []\n', "[grid] lr: the grid entry is empty"),
    ('name = "t"\nseeds = "0:4"\n[grid]\nlr = 0.1\n', "must be a list of values"),
    ('name = "t"\nseeds = "5:2"\n', "'5:2' is reversed or empty"),
    ('name = "t"\nseeds = "0-4"\n', "seeds must be 'A:B'"),
    ('name = "t"\n', "seeds is missing"),
    ('name = "t"\nseeds = "0:4"\n[base]\nlr = 2.0\n', "lr must lie in (0, 1], got 2.0"),
    ('name = "t"\nseeds = "0:4"\n[base]\nintegrator = "rk4"\n', "unknown integrator 'rk4'"),
    ('name = "t"\nseeds = "0:4"\n[[arm]]\nname = "A"\nreward = "nosuchmod_xyz:fn"\n',
     "cannot import module 'nosuchmod_xyz'"),
    ('name = "t"\nseeds = "0:4"\n[[arm]]\nname = "A"\nreward_expr = "x +* 2"\n', "x +* 2"),
    ('name = "t"\nseeds = "0:4"\n[[arm]]\nname = "A"\n[[arm]]\nname = "A"\n',
     "two arms are named 'A'"),
    ('name = "t"\nseeds = "0:4"\n[[arm]]\nname = "A"\n[[arm]]\nname = "B"\n',
     "have the same config"),
    ('name = "t"\nseeds = "0:4"\nstrata = ["lr"]\n', "strata names 'lr'"),
    ('name = "t"\nseeds = "0:4"\n[measure]\nexit_within = 80\n', "exit_within 80 exceeds"),
    ('name = "t"\nseeds = "0:4"\n[measure]\neval_carts = [1.0]\n', "eval_carts must be"),
    ('name = "t"\nseeds = "0:4"\n[base]\nreward = "R1"\nreward_expr = "x"\n',
     "reward or reward_expr, not both"),
    ('name = "t"\nseeds = "0:4"\n[base]\nlr = 0.1\n[grid]\nlr = [0.2]\n', "both in [base]"),
    ('name = "a b"\nseeds = "0:4"\n', "name must be a string of letters"),
    ('name = "t"\nseeds = "0:4"\n[base\n', "not valid TOML"),
]


@pytest.mark.parametrize("text, match", BAD)
@pytest.mark.parametrize("command", ["run", "status"])
def test_malformed_study_exits_2_one_line_nothing_written(tmp_path, monkeypatch, capsys,
                                                          text, match, command):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    monkeypatch.chdir(tmp_path)
    assert main(["study", command, str(f), "--no-progress"] if command == "run"
                else ["study", command, str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err, err
    assert err.startswith(f"cartpos study: error: study file {str(f)!r}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_missing_file_names_the_builtins(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["study", "run", "nope.toml"]) == 2
    err = capsys.readouterr().err
    assert re.search(r"study file 'nope.toml' not found \(built-in studies: .*paper", err)
    with pytest.raises(StudyError, match="seeds"):
        study_from_dict({"name": "x", "seeds": 3})
    assert list(tmp_path.iterdir()) == []


def test_eval_grid_adds_every_cart_of_a_grid_after_eval_carts():
    s = study_from_dict({"name": "g", "seeds": "0:1", "measure": {
        "eval_carts": [[-1.01, 10.0]], "eval_grid": {"alphas": [-1.1, -0.9], "betas": [9, 11]}}})
    assert s.eval_carts == ((-1.01, 10.0), (-1.1, 9.0), (-1.1, 11.0), (-0.9, 9.0), (-0.9, 11.0))


@pytest.mark.parametrize("grid, match", [
    ({"alphas": [-1.0]}, "eval_grid betas must be a non-empty list of numbers, got None"),
    ({"alphas": [], "betas": [10]}, "eval_grid alphas must be a non-empty list of numbers"),
    ({"alphas": [-1.0], "betas": ["x"]}, r"eval_grid betas .* got \['x'\]"),
    ({"alphas": [-1.0], "betas": [10], "gammas": [1]}, "unknown key 'gammas'"),
    ({"alphas": [-20.0], "betas": [10]}, r"eval cart \(-20, 10\)"),
])
def test_bad_eval_grid_is_one_line(grid, match):
    with pytest.raises(StudyError, match=match):
        study_from_dict({"name": "g", "seeds": "0:1", "measure": {"eval_grid": grid}})


# ---------------------------------------------------------------------- the one schema
def _choice_fields():
    """The schema's words a study file takes (a deep agent's and an environment's not)."""
    from cartpos.core.validate import FIELDS
    from cartpos.study.spec import FIELD_TYPES

    return [f for f in FIELDS.values() if f.kind == "choice" and f.name in FIELD_TYPES]


@pytest.mark.parametrize("field", _choice_fields(), ids=lambda f: f.name)
def test_every_word_of_the_schema_is_checked_in_a_study_file_where_it_is_given(field):
    """A choice field's unknown word (or a non-string) is refused at its place in the file."""
    text = f'name = "t"\nseeds = "0:4"\n[base]\n{field.name} = "nope"\n'
    with pytest.raises(StudyError, match=re.escape(
            f"study file 's.toml', [base]: unknown {field.name} 'nope'; allowed: "
            + ", ".join(repr(c) for c in field.choices))):
        study_from_dict(_toml(text), "s.toml")
    text = f'name = "t"\nseeds = "0:4"\n[grid]\n{field.name} = [3]\n'
    with pytest.raises(StudyError, match=re.escape(
            f"study file 's.toml', [grid] {field.name}: {field.name} must be one of")):
        study_from_dict(_toml(text), "s.toml")
    for word in field.choices:  # each choice is accepted
        good = f'name = "t"\nseeds = "0:4"\n[base]\n{field.name} = "{word}"\n'
        config = study_from_dict(_toml(good), "s.toml").cells[0].config
        assert getattr(config, field.name) == word


STUDY_VALUES = [
    ("chunk_size = 0\n", "study file 's.toml': chunk_size must be an integer >= 1, got 0"),
    ("chunk_size = 2.0\n", "chunk_size must be an integer >= 1, got 2.0"),
    ('chunk_size = "8"\n', "chunk_size must be an integer >= 1, got '8'"),
    ('title = 5\n', "study file 's.toml': title must be a string, got 5"),
    ('description = ["x"]\n', "description must be a string, got ['x']"),
    ("[measure]\nband = 0\n", "[measure]: band must be a number > 0 (m), got 0"),
    ("[measure]\nband = inf\n", "[measure]: band must be a number > 0 (m), got inf"),
    ('[measure]\nband = "1"\n', "[measure]: band must be a number > 0 (m), got '1'"),
    ("[measure]\nhold = 0\n", "[measure]: hold must be an integer >= 1 (steps), got 0"),
    ("[measure]\nhold = true\n", "[measure]: hold must be an integer >= 1 (steps), got True"),
    ("[measure]\nexit_within = 1.5\n",
     "[measure]: exit_within must be an integer >= 1 (steps), got 1.5"),
    ('[[arm]]\nname = "A"\nexit_within = -2\n',
     "arm 'A': exit_within must be an integer >= 1 (steps), got -2"),
    ('[base]\nreward = 3\n', "[base]: reward must be a string, got 3"),
    ('[base]\nstate = ["exact"]\n', "[base]: state must be a string, got ['exact']"),
]
"""A study file's own values, refused by the schema (the text after ``seeds``, the message)."""


@pytest.mark.parametrize("text, match", STUDY_VALUES)
def test_a_study_files_own_values_are_refused_by_the_schema(text, match):
    with pytest.raises(StudyError, match=re.escape(match)) as exc:
        study_from_dict(_toml('name = "t"\nseeds = "0:4"\n' + text), "s.toml")
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("name", ["x\n", "a b", "../etc", "", "-x"])
def test_a_study_name_is_matched_whole(name):
    with pytest.raises(StudyError, match="name must be a string of letters"):
        study_from_dict({"name": name, "seeds": "0:4"}, "s.toml")


def test_the_schema_knows_every_config_field_and_the_switch_words():
    """Every study-settable config field is a schema entry, and the variant switches' words
    are the schema's. (A study file's voltage set is read as a list or a spec string first:
    cartpos.study.spec._voltage_set; the schema's ``voltages`` is the environments'.)"""
    from cartpos.core.dynamics import INTEGRATORS
    from cartpos.core.keying import OBSERVATIONS
    from cartpos.core.schedules import CLOCKS, SCHEDULES
    from cartpos.core.validate import FIELDS
    from cartpos.study.spec import FIELD_TYPES

    assert set(FIELD_TYPES) <= set(FIELDS)  # the switches: tests/test_schema.py
    assert (INTEGRATORS, SCHEDULES, OBSERVATIONS, CLOCKS) == tuple(
        FIELDS[n].choices for n in ("integrator", "schedule", "observation", "eps_clock"))


def _toml(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)
