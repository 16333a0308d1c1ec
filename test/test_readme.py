"""The README and its documentation pages say what runs: the API example runs as printed, the
quick start names the scripts CI runs, every command of the README exists, every page the
README links exists, the README stays a front page, and the benchmark index lists every
benchmark."""
import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / 'README.md'
API_PAGE = README.parent / 'docs' / 'api.md'
BENCHMARKS = README.parent / 'benchmarks'


def test_api_page_example_runs():
    text = API_PAGE.read_text()
    blocks = re.findall(r'```python\n(.*?)```', text, flags=re.S)
    assert blocks, 'docs/api.md has no python example'
    ns: dict = {}
    exec(compile(blocks[0], 'docs/api.md', 'exec'), ns)
    res = ns['res']
    assert res.converged and res.lower <= res.value <= res.upper
    np.testing.assert_allclose(res.learner_marginals.sum(1), 1.0)
    assert ns['fitted'].converged


def test_readme_quick_start_names_the_scripts_ci_runs():
    text = README.read_text()
    assert 'bash run.sh' in text and 'bash test.sh' in text
    ci = (README.parent / '.ci' / 'run').read_text()
    assert 'bash test.sh' in ci


def test_readme_links_and_figures_exist():
    """Every relative link and image of the README and of each docs page points at a file."""
    pages = [README] + sorted((README.parent / 'docs').glob('*.md'))
    for page in pages:
        for target in re.findall(r'\]\(([^)#]+)(?:#[^)]*)?\)', page.read_text()):
            if '://' in target:
                continue
            assert (page.parent / target).exists(), f'{page.name} links to missing {target}'


def _console_scripts() -> dict:
    """The console scripts setup.py declares: name -> module."""
    text = (README.parent / 'setup.py').read_text()
    return dict(re.findall(r"'([\w-]+) = ([\w.]+):\w+'", text))


def test_readme_commands_exist():
    """Every command the README shows in backticks runs something that is there."""
    import importlib.util
    scripts = _console_scripts()
    assert 'aioc-grid' in scripts and 'aioc-camera' in scripts, scripts
    text = README.read_text()
    blocks = re.findall(r'```\w*\n(.*?)```', text, flags=re.S)
    shown = [line.split('#')[0].strip() for block in blocks for line in block.splitlines()]
    shown += re.findall(r'`([^`]+)`', re.sub(r'```.*?```', '', text, flags=re.S))
    commands = [c for c in shown if re.match(r'(bash |python |aioc-)', c)]
    assert len(commands) >= 5, commands
    for command in commands:
        words = command.split()
        if words[0] == 'bash':
            assert (README.parent / words[1]).is_file(), command
        elif words[0] == 'python' and words[1] == '-m':
            assert importlib.util.find_spec(words[2]) is not None, command
        elif words[0] == 'python':
            assert (README.parent / words[1]).is_file(), command
        else:
            assert words[0] in scripts, command
            assert importlib.util.find_spec(scripts[words[0]]) is not None, command


def test_readme_is_a_front_page_and_the_docs_name_no_sessions_or_issues():
    """At most 150 lines; neither the README nor a docs page cites a work session or an issue."""
    assert len(README.read_text().splitlines()) <= 150
    for page in [README] + sorted((README.parent / 'docs').glob('*.md')):
        text = page.read_text()
        assert not re.search(r'\bsessions?\b', text, flags=re.I), page.name
        assert not re.search(r'\bissues? *#?\d|(?<![\w&/])#\d+\b', text, flags=re.I), page.name


def test_benchmark_index_lists_every_benchmark():
    index = (BENCHMARKS / 'README.md').read_text()
    scripts = sorted(p.name for p in BENCHMARKS.iterdir()
                     if p.suffix in ('.py', '.sh') or p.is_dir() and p.name != '__pycache__')
    assert scripts, 'no benchmarks found'
    missing = [name for name in scripts if f'`{name}`' not in index]
    assert not missing, f'benchmarks/README.md does not list {missing}'
