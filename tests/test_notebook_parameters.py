"""Chapter parameters: declared in one cell, checked in the next, refused by name before work."""

import os
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from vfilc.book import notebook
from vfilc.book.notebook import (
    NOTEBOOK_PARAMETERS,
    check_notebook_parameter,
    check_parameters,
    declared_parameters,
    injected_names,
    parameters_markdown,
)
from vfilc.book.reproduce import source_notebooks
from vfilc.core.config import ConfigError

ROOT = Path(__file__).resolve().parent.parent
CHAPTERS = source_notebooks()


def _write(tmp_path, source, name="07_test"):
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell("# t"),
        nbformat.v4.new_code_cell(source, metadata={"tags": ["parameters"]}),
    ]
    path = tmp_path / f"{name}.ipynb"
    nbformat.write(nb, path)
    return path


def test_declared_parameters_are_read_with_default_and_comment(tmp_path):
    path = _write(tmp_path, 'profile = "full"  # how much to run\nseed = 3\nworkers = 2  # procs')
    got = declared_parameters(path)
    assert list(got) == ["profile", "seed", "workers"]
    assert got["profile"].default == '"full"' and got["profile"].comment == "how much to run"
    assert got["seed"].default == "3" and got["seed"].comment == ""
    assert got["workers"].comment == "procs"


def test_a_parameters_cell_with_code_or_missing_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="only assignments"):
        declared_parameters(_write(tmp_path, "profile = 'ci'\nprint(profile)"))
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("profile = 'ci'")]
    nbformat.write(nb, tmp_path / "none.ipynb")
    with pytest.raises(ConfigError, match="exactly one code cell tagged 'parameters'"):
        declared_parameters(tmp_path / "none.ipynb")
    for name, text in {"text": "not json", "empty": "{}", "nocells": '{"nbformat": 4}'}.items():
        (tmp_path / f"{name}.ipynb").write_text(text)
        with pytest.raises(ConfigError, match=f"notebook .*{name}.ipynb cannot be read"):
            declared_parameters(tmp_path / f"{name}.ipynb")


def test_injected_names_come_only_from_papermills_cells():
    history = [
        "",
        'profile = "full"\nseed = 0',  # the notebook's own parameters cell
        '# Parameters\nprofil = "ci"\nseed = 3\n',  # papermill's
        "# Parameters of my own\nx = f(1)\n",  # a comment alike, but not assignments only
        '# Parameters\nworkers = 0\nprofil = "ci"\n',
    ]
    assert injected_names(history) == ["profil", "seed", "workers"]
    assert injected_names([]) == []


def _namespace(history, **values):
    return {"In": list(history), **values}


def test_typo_is_refused_with_the_chapters_parameters_and_the_nearest_name():
    ns = _namespace(['# Parameters\nprofil = "ci"\n'], profile="full", workers=2, address=None)
    with pytest.raises(ConfigError) as err:
        check_parameters("06_wiping", ns)
    msg = str(err.value)
    assert "'profil' is not a parameter of 06_wiping" in msg
    assert "profile, workers, address" in msg and "did you mean 'profile'" in msg


@pytest.mark.parametrize(
    "name, value, words",
    [
        ("profile", "huge", ["profile", "'ci'", "'full'", "'paper'", "'huge'"]),
        ("profile", 3, ["profile", "(int)"]),
        ("workers", 0, ["workers", "integer >= 1", "0"]),
        ("workers", "2", ["workers", "integer >= 1", "'2'"]),
        ("address", "", ["address", "None", "tcp://"]),
        ("address", 8786, ["address", "8786"]),
    ],
)
def test_bad_values_are_refused_by_name_with_what_is_allowed(name, value, words):
    ns = _namespace([], profile="full", workers=2, address=None)
    ns[name] = value
    with pytest.raises(ConfigError) as err:
        check_parameters("06_wiping", ns)
    for w in words:
        assert w in str(err.value)


def test_good_values_pass():
    ns = _namespace(
        ['# Parameters\nprofile = "ci"\nworkers = 1\n'],
        profile="ci",
        workers=1,
        address="tcp://127.0.0.1:8786",
    )
    check_parameters("06_wiping", ns)
    check_parameters("01_ilc", _namespace([], profile="paper", seed=0))


def test_a_declared_parameter_that_is_not_set_is_named():
    with pytest.raises(ConfigError, match="parameter 'seed' of 01_ilc is not set"):
        check_parameters("01_ilc", _namespace([], profile="ci"))


def test_an_unknown_chapter_is_refused():
    with pytest.raises(ConfigError, match="no source notebook"):
        check_parameters("99_nothing", {})


@pytest.mark.parametrize(
    "name, good, bad",
    [
        ("profile", ["ci", "full", "paper"], ["CI", None, 1]),
        ("seed", [0, 7], [-1, 1.5, True, "0"]),
        ("workers", [1, 16], [0, -2, 2.0, False, "2"]),
        ("address", [None, "local-dask", "tcp://10.0.0.1:8786", "host:8786"], ["", "x", 1]),
    ],
)
def test_each_rule(name, good, bad):
    for v in good:
        assert check_notebook_parameter(name, v) == v
    for v in bad:
        with pytest.raises(ConfigError, match=name):
            check_notebook_parameter(name, v)
    with pytest.raises(ConfigError, match="not a known notebook parameter"):
        check_notebook_parameter("profil", "ci")


@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.name)
def test_every_chapter_checks_its_parameters_in_the_next_cell(path):
    nb = nbformat.read(path, as_version=4)
    i = next(k for k, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", []))
    check = nb.cells[i + 1]
    assert check.cell_type == "code"
    assert check.source == (
        "from vfilc.book.notebook import check_parameters\n\n"
        f'check_parameters("{path.stem}", globals())'
    )
    declared = declared_parameters(path)
    assert "profile" in declared
    assert set(declared) <= set(NOTEBOOK_PARAMETERS), "every parameter needs a rule"


def test_parameter_list_names_every_chapter_and_parameter():
    table = parameters_markdown()
    for path in CHAPTERS:
        for name in declared_parameters(path):
            assert f"| `{path.stem}` | `{name}` |" in table
    assert "one of `ci`, `full`, `paper`" in table


# --- executed with papermill, on a fresh data folder ------------------------------------


def _wrong_type(declared):
    return {"profile": 3} if "seed" not in declared else {"seed": "zero"}


def _out_of_range(declared):
    return {"seed": -1} if "seed" in declared else {"workers": 0}


CASES = {
    "typo": lambda d: ({"profil": "ci"}, "'profil' is not a parameter"),
    "type": lambda d: (_wrong_type(d), next(iter(_wrong_type(d)))),
    "range": lambda d: (_out_of_range(d), next(iter(_out_of_range(d)))),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.stem)
def test_chapter_refuses_bad_parameters_before_any_work(path, case, tmp_path, monkeypatch):
    import papermill as pm
    from papermill.exceptions import PapermillExecutionError

    data = tmp_path / "data"
    monkeypatch.setenv("VFILC_DATA", str(data))
    params, named = CASES[case](declared_parameters(path))
    out = tmp_path / "out.ipynb"
    with pytest.raises(PapermillExecutionError) as err:
        pm.execute_notebook(
            str(path),
            str(out),
            parameters=params,
            kernel_name="vfilc",
            cwd=str(ROOT),
            progress_bar=False,
            log_output=False,
        )
    assert err.value.ename == "ConfigError"
    assert named in err.value.evalue
    assert "check_parameters(" in err.value.source  # it stopped in the check cell
    ran = [c for c in nbformat.read(out, as_version=4).cells if c.get("execution_count")]
    assert len(ran) == 3  # the parameters, papermill's and the check: nothing else ran
    assert not data.exists() or not any(data.iterdir())  # and nothing was written


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, words",
    [
        (["-p", "profil", "ci"], ["ConfigError", "'profil' is not a parameter of 06_wiping"]),
        (["-p", "profile", "ci", "-p", "workers", "0"], ["ConfigError", "workers", ">= 1"]),
    ],
    ids=["typo", "zero-workers"],
)
def test_the_commands_of_issue_14_are_refused(args, words, tmp_path):
    """`papermill notebooks/06_wiping.ipynb out.ipynb -p profil ci` and `-p workers 0`."""
    env = dict(os.environ, VFILC_DATA=str(tmp_path / "data"))
    papermill = str(Path(sys.executable).with_name("papermill"))
    done = subprocess.run(
        [papermill, "notebooks/06_wiping.ipynb", str(tmp_path / "out.ipynb"), *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode != 0
    for w in words:
        assert w in done.stdout + done.stderr
    assert not (tmp_path / "data").exists()


def test_notebooks_folder_is_the_projects():
    assert notebook.NOTEBOOKS == ROOT / "notebooks"
