"""A campaign's table and controller × scenario heat map (``benchctl campaign``, ``benchctl report CAMPAIGN``).

A campaign folder holds one run folder per scenario and ``campaign.json``: one
row per scenario with its parameters and the figures of its ``results.json``
(success with the Wilson 95 % interval, median and p90 time to tolerance, p95
final error). This module turns those rows into the Markdown table, the heat
map (success rate of each controller in each bench scenario) and the report's
campaign section. It reads the rows only; every number in them comes from the
scenario's analysed run.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any, Sequence

HEATMAP = "heatmap.png"


def _f(x, p: int = 2) -> str:
    if x is None:
        return "-"
    return f"{x:.{p}f}" if isinstance(x, float) else str(x)


def table_rows(rows: Sequence[dict]) -> tuple[list[str], list[list[str]]]:
    """Header and cells of the campaign table, one line per scenario.

    Parameters
    ----------
    rows : sequence of dict
        The ``scenarios`` rows of ``campaign.json``. ``scenario``, ``tube_m``, ``supply_bar``,
        ``prony_static_mNm``, ``tolerance_deg`` and ``within_s`` are required; ``bench_label``,
        ``controller_label``/``controller``, ``effects``, ``successes``, ``n``, ``success_rate``, ``ci95``,
        ``median_s``, ``p90_s``, ``final_error_p95_deg`` and ``thesis`` are optional.

    Returns
    -------
    header : list of str
        The column headings (units in the headings: m, bar, mN m, deg, s).
    cells : list of list of str
        The formatted cells, one list per row (``-`` where a value is missing).
    """
    header = [
        "scenario",
        "controller",
        "tube m",
        "supply bar",
        "Prony mN m",
        "effects",
        "tol deg / s",
        "success",
        "Wilson 95 %",
        "median s",
        "p90 s",
        "final error p95 deg",
        "thesis",
    ]
    out = []
    for r in rows:
        ci = r.get("ci95") or [None, None]
        out.append(
            [
                r.get("bench_label") or r["scenario"],
                r.get("controller_label") or r.get("controller"),
                f"{r['tube_m']:g}",
                f"{r['supply_bar']:g}",
                f"{r['prony_static_mNm']:g}",
                ", ".join(r.get("effects") or []) or "-",
                f"{r['tolerance_deg']:g} / {r['within_s']:g}",
                f"{r.get('successes')}/{r.get('n')} = {_f(r.get('success_rate'), 3)}",
                f"[{_f(ci[0], 3)}, {_f(ci[1], 3)}]",
                _f(r.get("median_s")),
                _f(r.get("p90_s")),
                _f(r.get("final_error_p95_deg")),
                r.get("thesis", "-"),
            ]
        )
    return header, out


def table_md(rows: Sequence[dict]) -> str:
    """The campaign table as Markdown (see :func:`table_rows`).

    Parameters
    ----------
    rows : sequence of dict
        The ``scenarios`` rows of ``campaign.json``.

    Returns
    -------
    str
        The header line, the separator line and one line per row, each ending in a newline.
    """
    header, cells = table_rows(rows)
    text = "| " + " | ".join(header) + " |\n|" + "---|" * len(header) + "\n"
    return text + "".join("| " + " | ".join(c) + " |\n" for c in cells)


def grid(rows: Sequence[dict]) -> tuple[list[str], list[str], list[list[dict | None]]]:
    """``(controllers, benches, cells)``: the rows arranged controller × bench scenario, in campaign order.

    Parameters
    ----------
    rows : sequence of dict
        The ``scenarios`` rows of ``campaign.json``; a row is placed by its ``controller_label`` (else
        ``controller``) and its ``bench_label`` (else ``scenario``).

    Returns
    -------
    controllers : list of str
        Controller labels in first-seen order.
    benches : list of str
        Bench scenario labels in first-seen order.
    cells : list of list of dict or None
        ``cells[i][j]`` is the row of controller ``i`` in bench scenario ``j`` (the last one if several),
        or None.
    """
    ctrls: list[str] = []
    benches: list[str] = []
    for r in rows:
        c, b = r.get("controller_label") or r.get("controller"), r.get("bench_label") or r["scenario"]
        if c not in ctrls:
            ctrls.append(c)
        if b not in benches:
            benches.append(b)
    cells: list[list[dict | None]] = [[None] * len(benches) for _ in ctrls]
    for r in rows:
        c, b = r.get("controller_label") or r.get("controller"), r.get("bench_label") or r["scenario"]
        cells[ctrls.index(c)][benches.index(b)] = r
    return ctrls, benches, cells


def heatmap(rows: Sequence[dict], path: str | Path, title: str = "") -> Path:
    """Heat map of the success rate, controller (rows) × bench scenario (columns), each cell annotated
    with its rate in percent and the lower Wilson bound; written as a PNG.

    Parameters
    ----------
    rows : sequence of dict
        The ``scenarios`` rows of ``campaign.json`` (``success_rate`` as a fraction in [0, 1], ``ci95``).
    path : str or Path
        The PNG to write (parent folders created).
    title : str, optional
        Figure title. Default: the success criterion of the first row (``tolerance_deg`` in degrees,
        ``within_s`` in s).

    Returns
    -------
    Path
        The written PNG.
    """
    import numpy as np
    from matplotlib.colors import LinearSegmentedColormap

    from analysis import figures as F

    ctrls, benches, cells = grid(rows)
    rate = np.full((len(ctrls), len(benches)), np.nan)
    for i, line in enumerate(cells):
        for j, r in enumerate(line):
            if r is not None and r.get("success_rate") is not None:
                rate[i, j] = r["success_rate"]
    cmap = LinearSegmentedColormap.from_list("success", ["#cf222e", "#f5d76e", "#1a7f37"])
    with F.styled():
        fig, ax = F.new_figure(figsize=(max(6.0, 0.62 * len(benches) + 2.5), 0.55 * len(ctrls) + 2.4))
        im = ax.imshow(rate, cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto")
        for i, line in enumerate(cells):
            for j, r in enumerate(line):
                if r is None or r.get("success_rate") is None:
                    continue
                lo = (r.get("ci95") or [None])[0]
                text = f"{100 * r['success_rate']:.0f}" + (f"\n≥{100 * lo:.0f}" if lo is not None else "")
                ax.text(
                    j,
                    i,
                    text,
                    ha="center",
                    va="center",
                    fontsize=6.5,
                    color="white" if r["success_rate"] < 0.35 or r["success_rate"] > 0.85 else "black",
                )
        ax.set_xticks(range(len(benches)))
        ax.set_xticklabels(benches, rotation=60, ha="right", fontsize=7)
        ax.set_yticks(range(len(ctrls)))
        ax.set_yticklabels(ctrls, fontsize=8)
        ax.grid(False)
        tol = rows[0]["tolerance_deg"] if rows else None
        within = rows[0]["within_s"] if rows else None
        ax.set_title(
            title or f"success rate [%] (lower Wilson 95 % bound below): ±{tol:g}° within {within:g} s", fontsize=9
        )
        fig.colorbar(im, ax=ax, fraction=0.03, pad=0.01)
        return F.save(fig, path)


def load(folder: str | Path) -> dict[str, Any] | None:
    """``campaign.json`` of a campaign folder, or None.

    Parameters
    ----------
    folder : str or Path
        The campaign folder.

    Returns
    -------
    dict or None
        The parsed ``campaign.json``, or None if the folder has none.
    """
    p = Path(folder) / "campaign.json"
    if not p.is_file():
        return None
    return json.loads(p.read_text())


def campaign_folder(run_paths: Sequence[str | Path]) -> Path | None:
    """The campaign folder the runs all belong to (their common parent holding campaign.json), or None.

    Parameters
    ----------
    run_paths : sequence of str or Path
        Run folders.

    Returns
    -------
    Path or None
        The resolved common parent folder, or None if the runs have different parents or the parent holds
        no ``campaign.json``.
    """
    parents = {Path(p).resolve().parent for p in run_paths}
    if len(parents) != 1:
        return None
    (parent,) = parents
    return parent if (parent / "campaign.json").is_file() else None


def render_section(folder: str | Path, fmt: str, base_dir: str | Path | None = None) -> str:
    """The report's campaign section: the table and the heat map (embedded in HTML; in Markdown linked
    relative to ``base_dir``, where the report is written).

    Parameters
    ----------
    folder : str or Path
        The campaign folder.
    fmt : str
        ``"html"`` for HTML; any other value gives Markdown.
    base_dir : str or Path, optional
        Markdown only: the folder the heat-map link is made relative to. Default: the heat-map path as given.

    Returns
    -------
    str
        The section, or an empty string if the folder has no ``campaign.json``. The heat map is included
        only if ``heatmap.png`` exists in the folder.
    """
    doc = load(folder)
    if doc is None:
        return ""
    rows = doc.get("scenarios") or []
    header, cells = table_rows(rows)
    fig = Path(folder) / HEATMAP
    name = Path(folder).name
    if fmt == "html":
        out = [
            f"<h2>Campaign {html.escape(name)}</h2>\n<table><tr>"
            + "".join(f"<th>{html.escape(h)}</th>" for h in header)
            + "</tr>\n"
        ]
        out += ["<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in line) + "</tr>\n" for line in cells]
        out.append("</table>\n")
        if fig.is_file():
            data = base64.b64encode(fig.read_bytes()).decode("ascii")
            out.append(
                f'<figure><img alt="controller x scenario heat map" src="data:image/png;base64,{data}"/>'
                "<figcaption>success rate, controller × scenario</figcaption></figure>\n"
            )
        return "".join(out)
    out = f"## Campaign {name}\n\n" + table_md(rows) + "\n"
    if fig.is_file():
        import os

        link = os.path.relpath(fig.resolve(), Path(base_dir).resolve()) if base_dir is not None else str(fig)
        out += f"![controller x scenario heat map]({Path(link).as_posix()})\n\n"
    return out
