"""Every file the code and the docs cite inside the repository exists; the README stays short.

A clone has no ../shared: the code's ``METHOD.md §`` and ``ARCHITECTURE.md`` references
point into docs/, test files are cited by name, and the docs link each other relatively.
"""

from __future__ import annotations

import re
from pathlib import Path

from conftest import REPO

#: Repository paths as the code and docs write them (``docs/SPEED.md``, ``adf_vio/vio/imu.py``).
_PATH = re.compile(
    r'(?<![\w./-])((?:docs|adf_vio|test|config|scripts|launch|requirements|resource)'
    r'/[\w./-]*\w\.(?:md|py|yaml|txt|rviz|png|json|sh))'
)
#: A docs page cited by its name alone (``METHOD.md §3``, ``see SPEED.md``).
_PAGE = re.compile(r'(?<![\w./-])([A-Z][A-Z_]+\.md)\b')
#: A test module cited by its name alone (``test_vio_predict.py``).
_TEST = re.compile(r'(?<![\w./-])(test_\w+\.py)\b')
#: A relative Markdown link target (``[x](figures/a.png)``, ``[y](SPEED.md#speed)``).
_LINK = re.compile(r'\]\(([^)#\s]+)(?:#[^)]*)?\)')


def _sources() -> list[Path]:
    files = [REPO / 'README.md', *sorted((REPO / 'docs').glob('*.md'))]
    files += sorted((REPO / 'adf_vio').rglob('*.py'))
    files += sorted((REPO / 'config').glob('*.yaml'))
    return files


def _missing(path: Path, text: str) -> list[str]:
    tests = {p.name for p in (REPO / 'test').rglob('test_*.py')}
    out = []
    for ref in _PATH.findall(text):
        if not (REPO / ref).exists():
            out.append(ref)
    for page in _PAGE.findall(text):
        if page not in {'README.md'} and not (REPO / 'docs' / page).is_file():
            out.append(page)
    for name in _TEST.findall(text):
        if name not in tests:
            out.append(name)
    if path.suffix == '.md':
        for target in _LINK.findall(text):
            if '://' in target or target.startswith('../shared') or '<' in target:
                continue
            if not (path.parent / target).exists():
                out.append(target)
    return out


def test_every_file_the_code_and_docs_cite_exists() -> None:
    problems = []
    for path in _sources():
        text = path.read_text()
        problems += [f'{path.relative_to(REPO)}: {ref}' for ref in _missing(path, text)]
    assert problems == []


def test_the_readme_is_for_users_and_short() -> None:
    lines = (REPO / 'README.md').read_text().splitlines()
    assert len(lines) <= 300
    # the first lines hold exactly the two set-up commands
    commands = [line.split('#')[0].strip() for line in lines[:8] if line.startswith('scripts/')]
    assert commands == ['scripts/demo', 'scripts/test']
