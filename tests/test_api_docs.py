"""docs/api.md's examples run as written (in order, in one namespace), and the README's
one-liner works; the API's objects are typed and take scenario objects."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _blocks(md: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", md.read_text(), re.S)


@pytest.mark.slow
def test_every_example_of_the_api_page_runs(capsys: pytest.CaptureFixture[str]) -> None:
    blocks = _blocks(ROOT / "docs" / "api.md")
    assert len(blocks) >= 6
    ns: dict[str, object] = {"__name__": "api_docs"}
    for k, code in enumerate(blocks):
        try:
            exec(compile(code, f"docs/api.md block {k + 1}", "exec"), ns)
        except Exception as err:
            raise AssertionError(f"docs/api.md block {k + 1} failed: {err!r}\n{code}") from err
    out = capsys.readouterr().out
    assert "Result(hoas-paln on random_1-s0 seed 0" in out
    assert "Comparison(8 runs, 0 failed" in out
    r = ns["r"]
    assert 0.0 <= r.completion_rate <= 1.0 and len(r.epochs) == 12  # type: ignore[attr-defined]


@pytest.mark.slow
def test_the_readme_one_liner_works_as_written(tmp_path: Path) -> None:
    readme = (ROOT / "README.md").read_text()
    line = ('python -c "import swarm; r = swarm.run(\'random_1\', algo=\'hoas-paln\', seed=0); '
            'print(r.completion_rate)"')
    assert line in readme
    code = line.split('"')[1]
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert 0.5 < float(p.stdout.strip()) <= 1.0  # HoAs-PALN on the default scenario


def test_a_bad_argument_is_a_clear_error_not_a_traceback_of_internals() -> None:
    import swarm
    from swarm.agent.registry import AlgorithmError

    with pytest.raises(AlgorithmError, match="unknown algorithm 'nope'; valid: "):
        swarm.run("random_10", algo="nope", transport="memory")
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        swarm.nothing  # noqa: B018
