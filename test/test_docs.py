"""Every reference in the code, the config and the README points into the repository."""

import os
import re
import subprocess

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CITE = re.compile(r'docs/MODEL\.md[ §]*(?:§ ?)?((?:[0-9]+(?:\.[0-9]+)?)|Appendix A|A\b)')
DOC = re.compile(r'\b((?:docs|shared)/[A-Za-z_]+\.md)')


def _tracked():
    out = subprocess.run(['git', 'ls-files'], cwd=REPO, capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip('not a git checkout')
    return [f for f in out.stdout.split() if f.endswith(('.py', '.yaml', '.md', '.cfg'))
            and not f.startswith('docs/results/')]


def _sections():
    text = open(os.path.join(REPO, 'docs', 'MODEL.md'), encoding='utf-8').read()
    found = set()
    for line in text.splitlines():
        m = re.match(r'#{2,3} (Appendix A|[0-9]+(?:\.[0-9]+)?)\b', line)
        if m:
            found.add(m.group(1).rstrip('.'))
    return found


def test_cited_documents_exist_and_none_is_outside_the_repository():
    missing = {}
    for f in _tracked():
        for doc in DOC.findall(open(os.path.join(REPO, f), encoding='utf-8').read()):
            if doc.startswith('shared/') or not os.path.isfile(os.path.join(REPO, doc)):
                missing.setdefault(f, set()).add(doc)
    assert missing == {}


def test_every_cited_model_section_exists():
    sections = _sections()
    assert {'1.6', '2.8', '2.9', '6', 'Appendix A'} <= sections   # the parser reads headings
    bad = {}
    for f in _tracked():
        for sec in CITE.findall(open(os.path.join(REPO, f), encoding='utf-8').read()):
            sec = 'Appendix A' if sec in ('A', 'Appendix A') else sec.rstrip('.')
            if sec not in sections:
                bad.setdefault(f, set()).add(sec)
    assert bad == {}
