"""The README's figure: its command runs and draws it (docs/readme_figure.py).

The script is run as the README says, shortened (``--duration 0.05``, two runs of 50
ticks) and into a temporary file, so that a change that breaks it fails here; the
committed PNG is the one the README links.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from matplotlib.image import imread

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "docs" / "readme_figure.py"
PNG = ROOT / "docs" / "readme_figure.png"


def test_the_readme_names_the_command_and_links_the_figure() -> None:
    """The README links docs/readme_figure.png and gives the script's own command."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "](docs/readme_figure.png)" in text
    assert ".venv/bin/python docs/readme_figure.py" in text
    assert PNG.is_file()
    assert imread(PNG).shape[:2] == (550, 800)   # 8 x 5.5 in at 100 dpi


def test_the_command_draws_the_figure(tmp_path: Path) -> None:
    """The script exits 0 and writes a PNG of the figure's size (8 x 5.5 in at 100 dpi)
    with two panels' worth of drawing: not blank (more than 5 % of the pixels not white)."""
    out = tmp_path / "figure.png"
    proc = subprocess.run([sys.executable, str(SCRIPT), "--duration", "0.05", "--out",
                           str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip() == str(out)
    img = imread(out)
    assert img.shape[:2] == (550, 800)
    drawn = (img[:, :, :3] < 0.95).any(axis=2).mean()
    assert drawn > 0.05, drawn
