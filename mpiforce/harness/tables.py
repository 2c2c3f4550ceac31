"""Writing a measurement's table and figure, with the command that made them."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path


def command_line() -> str:
    """The command that is running, as a user would type it."""
    return " ".join(shlex.quote(a) for a in [Path(sys.executable).name, *sys.argv])


def markdown_table(header: list, rows: list) -> list[str]:
    """Lines of a Markdown table."""
    return ["| " + " | ".join(map(str, header)) + " |", "|" + "---|" * len(header)] + \
        ["| " + " | ".join(map(str, row)) + " |" for row in rows]


def write_table(stem, lines: list, data=None) -> Path:
    """Write ``stem.md`` (``lines``, then the command that made it) and, with ``data``, ``stem.json``."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    text = "\n".join(lines) + f"\n\nMade by: `{command_line()}`\n"
    md = stem.with_name(stem.name + ".md")
    md.write_text(text)
    if data is not None:
        stem.with_name(stem.name + ".json").write_text(json.dumps(data, indent=1, default=float))
    return md


def save_figure(fig, stem, formats=("png", "pdf"), dpi=130) -> list[Path]:
    """Save ``fig`` as ``stem.png`` and ``stem.pdf`` (tight layout) and close it."""
    import matplotlib.pyplot as plt
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    out = []
    for ext in formats:
        path = stem.with_name(f"{stem.name}.{ext}")
        fig.savefig(path, dpi=dpi)
        out.append(path)
    plt.close(fig)
    return out


def pyplot():
    """matplotlib's pyplot on the Agg backend (no screen needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt
