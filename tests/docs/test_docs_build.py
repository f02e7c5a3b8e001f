"""The documentation site (mkdocs.yml: the user guide and the API reference from the docstrings) builds
with ``mkdocs build --strict`` and without one warning.

Needs the ``docs`` extra (``pip install -e '.[test,docs]'``, what ``.ci/run`` installs); without it the
test is skipped with that reason.
"""

import importlib.util
import subprocess
import sys

import pytest
from shipped_files import REPO_ROOT

ROOT = REPO_ROOT


def _missing(module: str) -> bool:
    """Whether ``module`` (dotted) cannot be imported here."""
    try:
        return importlib.util.find_spec(module) is None
    except ModuleNotFoundError:  # its parent package is missing
        return True


MISSING = [name for name in ("mkdocs", "mkdocstrings", "mkdocstrings_handlers.python") if _missing(name)]


@pytest.mark.skipif(bool(MISSING), reason=f"the docs extra is not installed (no {', '.join(MISSING)}): "
                                          "pip install -e '.[docs]'")
def test_site_builds_strict_without_warnings(tmp_path):
    site = tmp_path / "site"
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
                           str(ROOT / "mkdocs.yml"), "--site-dir", str(site)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300, check=False)
    output = done.stdout + done.stderr
    warnings = [line for line in output.splitlines() if "WARNING" in line]
    assert done.returncode == 0 and not warnings, f"mkdocs build --strict: rc {done.returncode}\n{output}"
    for page in ("index.html", "api/safety/index.html", "api/cli/index.html"):
        assert (site / page).is_file(), page
    # The API pages render the docstrings of every module, not just the package's own.
    assert 'id="svmpc.safety.braking_value"' in (site / "api/safety/index.html").read_text()
