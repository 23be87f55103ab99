"""docs/api.md's examples run as written (in order, in one namespace), and the README's
one-liner works; the API's objects are typed and take scenario objects."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import REPO_ROOT

ROOT = REPO_ROOT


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


def _script(tmp_path: Path, code: str) -> subprocess.CompletedProcess[str]:
    """``code`` as a plain script file (no ``__main__`` guard), run with ``python``."""
    script = tmp_path / "plain_script.py"
    script.write_text(code)
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=900)


@pytest.mark.slow
def test_the_api_page_runs_as_one_plain_script_without_a_main_guard(tmp_path: Path) -> None:
    # spawned workers that imported the caller's script would run it again in every
    # worker: `Comparison(0 runs, 8 failed)`, or the script's output many times over
    p = _script(tmp_path, "\n".join(_blocks(ROOT / "docs" / "api.md")))
    assert p.returncode == 0, p.stderr[-3000:]
    assert p.stdout.count("Comparison(8 runs, 0 failed") == 1, p.stdout[-2000:]
    assert p.stdout.count("Result(hoas-paln on random_1-s0 seed 0") == 1


@pytest.mark.slow  # a script process, a pool of two workers and two host processes
def test_a_plain_script_compares_two_rows_at_two_seeds_in_four_runs(tmp_path: Path) -> None:
    p = _script(tmp_path, 'import swarm\n'
                          'cmp = swarm.compare(["greedy", "hoas-paln"], "random_10", seeds=2, '
                          'limit_time=20, jobs=2, out="cmp")\n'
                          'print(cmp)\n'
                          'r = swarm.run("random_10", algo="greedy", processes=2, limit_time=10)\n'
                          'print(r)\n')
    assert p.returncode == 0, p.stderr[-3000:]
    assert "Comparison(4 runs, 0 failed" in p.stdout and p.stdout.count("Comparison(") == 1
    assert p.stdout.count("Result(greedy on random_10") == 1, p.stdout


def test_a_comparison_whose_runs_all_fail_raises_with_the_reason(tmp_path: Path) -> None:
    import swarm

    with pytest.raises(RuntimeError, match=r"every run of the comparison failed \(2\); the "
                                           r"first, greedy on random_10 .*seed 0: "):
        swarm.compare(["greedy"], "random_10", seeds=2, radius=-1.0, jobs=1,
                      out=tmp_path / "cmp")
