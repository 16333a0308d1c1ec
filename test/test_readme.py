"""The README and its documentation pages say what runs: the API example runs as printed, the
quick start names the scripts CI runs, and every page the README links exists."""
import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / 'README.md'
API_PAGE = README.parent / 'docs' / 'api.md'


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
