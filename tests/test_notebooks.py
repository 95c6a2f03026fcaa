"""Source notebooks are clean and parameterised; a chapter executes end to end."""

import json
from pathlib import Path

import nbformat
import pytest

from vfilc.book.reproduce import source_notebooks

ROOT = Path(__file__).resolve().parent.parent


def test_there_are_chapters():
    names = [p.name for p in source_notebooks()]
    assert "01_ilc.ipynb" in names


@pytest.mark.parametrize("path", source_notebooks(), ids=lambda p: p.name)
def test_source_notebook_is_stripped_and_parameterised(path):
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    tagged = [c for c in code if "parameters" in c.metadata.get("tags", [])]
    assert len(tagged) == 1, "exactly one cell tagged `parameters`"
    assert "profile =" in tagged[0].source
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in code), (
        f"{path.name} has outputs: run `make strip`"
    )


@pytest.mark.slow
def test_ilc_chapter_executes_with_ci_profile(tmp_path, monkeypatch):
    import papermill as pm

    monkeypatch.setenv("VFILC_DATA", str(tmp_path / "data"))
    out = tmp_path / "01_ilc.ipynb"
    pm.execute_notebook(
        str(ROOT / "notebooks" / "01_ilc.ipynb"),
        str(out),
        parameters={"profile": "ci"},
        kernel_name="vfilc",
        cwd=str(ROOT),
        progress_bar=False,
    )
    nb = json.loads(out.read_text())
    images = [
        o
        for c in nb["cells"]
        if c["cell_type"] == "code"
        for o in c.get("outputs", [])
        if "image/png" in o.get("data", {})
    ]
    assert len(images) >= 4  # plant, frequency grid, error grid, spectral radius
    from vfilc.book.checks import figure_problems, stderr_outputs

    assert figure_problems(nb) == []  # each figure numbered and captioned in the book
    assert stderr_outputs(nb) == []  # no progress bar or warning in the chapter
    texts = [
        "".join(text) if isinstance(text, list) else str(text)
        for c in nb["cells"]
        if c["cell_type"] == "code"
        for o in c.get("outputs", [])
        for text in [o.get("text", "")] + [v for k, v in o.get("data", {}).items()
                                          if k.startswith("text/")]
    ]  # fmt: skip
    shown = "\n".join(texts)
    assert "$VFILC_DATA/results/ilc_toy.csv" in shown  # where the table went, as a reader reads it
    assert str(tmp_path) not in shown and str(ROOT) not in shown  # no path of this machine
    assert "NaN" not in shown and "rows ×" not in shown
    table = (tmp_path / "data" / "results" / "ilc_toy.csv").read_text().splitlines()
    header = table[0].split(",")
    for col in (
        "task",
        "method",
        "f_cmd",
        "kp",
        "ki",
        "kd",
        "trial",
        "attempt",
        "iteration",
        "f_ref",
        "f_res",
        "success",
        "failure",
        "seed",
    ):
        assert col in header
    assert len(table) > 1


@pytest.mark.slow
def test_bad_profile_parameter_fails_in_the_first_cells(tmp_path):
    import papermill as pm
    from papermill.exceptions import PapermillExecutionError

    with pytest.raises(PapermillExecutionError) as err:
        pm.execute_notebook(
            str(ROOT / "notebooks" / "01_ilc.ipynb"),
            str(tmp_path / "out.ipynb"),
            parameters={"profile": "enormous"},
            kernel_name="vfilc",
            cwd=str(ROOT),
            progress_bar=False,
        )
    assert err.value.ename == "ConfigError" and "enormous" in err.value.evalue
