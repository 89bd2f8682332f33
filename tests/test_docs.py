"""The documentation site builds with warnings as errors: every page, every cross-reference between pages, and
the API reference generated from every module's docstrings."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_documentation_builds_without_a_warning(tmp_path):
    result = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                             str(ROOT / "docs"), str(tmp_path / "html")], check=False, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-4000:]
    for page in ("index", "env", "trackers", "api", "changelog"):
        assert (tmp_path / "html" / f"{page}.html").is_file()
    api = (tmp_path / "html" / "api.html").read_text()
    assert "Sph4StraightPathEnv" in api and "make_tracker" in api  # the docstrings made it in
