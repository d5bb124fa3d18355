"""Reports of one run or of several runs side by side: HTML, Markdown or JSON.

The report reads what the analysis left in each run folder (``results.json``,
``figures/*.png``) and the run's manifest; it never re-analyses. A run without
``results.json`` is reported as such.

HTML is one self-contained file (figures embedded as base64 PNG). Markdown has
the same content with figures as relative links. JSON is for machines:
``{"runs": [{"run_id", "path", "manifest", "results", "figures", ...}],
"comparison": {...}}`` (``comparison`` only with two runs or more).

Sections are pluggable: for a run of experiment kind ``K`` the report calls
``render_section_<fmt>(ctx)`` of the module registered for ``K`` in
:mod:`analysis.experiments` if it has one, then its format-independent
``render_section(ctx)``, else :func:`generic_section`. ``ctx``
is a :class:`SectionContext`; a renderer builds its section only through the
context's helpers (``heading``, ``paragraph``, ``table``, ``figure``), so one
function serves both HTML and Markdown and escaping is done in one place.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import itertools
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

from analysis import stats

__all__ = [
    "render",
    "write_report",
    "load_view",
    "RunView",
    "SectionContext",
    "generic_section",
    "manifest_summary",
    "flatten_scalars",
    "comparison",
]

FORMATS = ("html", "md", "json")

#: keys of results.json that are not metrics (shown elsewhere or too long for a table)
_NON_METRIC = ("experiment", "protocol", "thesis_reference", "notes", "run_status")


# --------------------------------------------------------------------------- loading


@dataclass
class RunView:
    """What the report knows about one run."""

    run_id: str
    path: Path
    manifest: dict
    results: dict | None
    results_error: str | None
    figures: list[Path] = field(default_factory=list)

    @property
    def kind(self) -> str | None:
        proto = self.manifest.get("protocol")
        if isinstance(proto, dict) and proto.get("experiment"):
            return str(proto["experiment"])
        if self.manifest.get("experiment"):
            return str(self.manifest["experiment"])
        if self.results and self.results.get("experiment"):
            return str(self.results["experiment"])
        return None


def _read_json(path: Path) -> tuple[Any, str | None]:
    if not path.is_file():
        return None, f"{path.name} missing"
    try:
        return json.loads(path.read_text(encoding="utf-8")), None
    except (OSError, ValueError) as exc:
        return None, f"{path.name} unreadable: {exc}"


def load_view(run) -> RunView:
    """A :class:`RunView` of a run folder path or of a ``RunData``-like object (``.path``, ``.manifest``).

    Parameters
    ----------
    run : str, os.PathLike or RunData-like
        A run folder path, or an object with ``.path`` (the run folder) and ``.manifest``
        (its manifest dict; ``None`` counts as empty). For a path, ``manifest.json`` is read from the folder
        (missing or unreadable gives an empty manifest).

    Returns
    -------
    RunView
        The run id (the manifest's ``run_id``, else the folder name), path, manifest, the parsed
        ``results.json`` (``None`` with ``results_error`` set when it is missing, unreadable or not a JSON
        object) and the sorted ``figures/*.png`` paths.
    """
    if isinstance(run, (str, os.PathLike)):
        path = Path(run)
        manifest, _ = _read_json(path / "manifest.json")
        manifest = manifest if isinstance(manifest, dict) else {}
    else:
        path = Path(run.path)
        manifest = dict(getattr(run, "manifest", None) or {})
    results, err = _read_json(path / "results.json")
    if err and "missing" in err:
        err = "results.json missing: the run has not been analysed (or the analysis failed)"
    if results is not None and not isinstance(results, dict):
        results, err = None, "results.json does not hold a JSON object"
    figdir = path / "figures"
    figs = sorted(figdir.glob("*.png")) if figdir.is_dir() else []
    run_id = str(manifest.get("run_id") or path.name)
    return RunView(run_id=run_id, path=path, manifest=manifest, results=results, results_error=err, figures=figs)


def _first(d: dict, *keys):
    for k in keys:
        v = d.get(k)
        if v not in (None, ""):
            return v
    return None


def manifest_summary(manifest: dict) -> dict[str, Any]:
    """The manifest fields a report header shows, tolerant of naming variants.

    Parameters
    ----------
    manifest : dict
        A run's ``manifest.json`` content. Its ``protocol`` may be a mapping (``name``, ``experiment``,
        ``seed``) or a string; ``backend`` and ``git`` may be strings or mappings.

    Returns
    -------
    dict of str to Any
        Keys ``protocol``, ``experiment``, ``backend``, ``status``, ``seed``, ``start_time``, ``end_time``,
        ``version`` and ``git_commit`` (``(dirty)`` appended for a dirty tree); ``None`` where the
        manifest has no such field.
    """
    proto = manifest.get("protocol")
    proto = proto if isinstance(proto, dict) else {}
    backend = manifest.get("backend")
    if isinstance(backend, dict):
        backend = _first(backend, "name", "kind", "type") or json.dumps(backend, sort_keys=True)
    git = _first(manifest, "git_commit", "git", "commit")
    if isinstance(git, dict):
        commit = _first(git, "commit", "sha", "hash")
        git = f"{commit}{' (dirty)' if git.get('dirty') else ''}" if commit else None
    seed = manifest.get("seed", proto.get("seed"))
    return {
        "protocol": proto.get("name")
        or _first(manifest, "protocol_name")
        or (manifest.get("protocol") if isinstance(manifest.get("protocol"), str) else None),
        "experiment": proto.get("experiment") or manifest.get("experiment"),
        "backend": backend,
        "status": manifest.get("status"),
        "seed": seed,
        "start_time": _first(manifest, "start_time", "started_at", "started", "start"),
        "end_time": _first(manifest, "end_time", "ended_at", "finished_at", "end"),
        "version": _first(manifest, "version", "package_version", "benchctl_version"),
        "git_commit": git,
    }


# --------------------------------------------------------------------------- metrics tables


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_interval(v) -> bool:
    return isinstance(v, list) and len(v) == 2 and all(x is None or _is_num(x) for x in v)


def flatten_scalars(d: dict, prefix: str = "", *, skip: Sequence[str] = ()) -> dict[str, Any]:
    """``{"a.b": scalar}`` for every scalar (number, bool, str, None) or 2-element
    numeric list (an interval) nested in ``d``; lists of objects are left out.

    Parameters
    ----------
    d : dict
        A (nested) mapping such as a ``results.json`` document.
    prefix : str, optional
        Prepended to every key (used in the recursion, ends with a dot). Default: no prefix.
    skip : sequence of str, optional
        Top-level keys to leave out (only applied while ``prefix`` is empty). Default: none.

    Returns
    -------
    dict of str to Any
        Dotted key to scalar or interval; a list of scalars is joined into one comma-separated string
        (``None`` items shown as an en dash).
    """
    out: dict[str, Any] = {}
    for k, v in d.items():
        if k in skip and not prefix:
            continue
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten_scalars(v, key + "."))
        elif v is None or isinstance(v, (bool, int, float, str)) or _is_interval(v):
            out[key] = v
        elif isinstance(v, list) and all(isinstance(x, (bool, int, float, str)) or x is None for x in v):
            out[key] = ", ".join("\u2013" if x is None else str(x) for x in v)
    return out


def fmt_value(v) -> str:
    """Human formatting of a results value (None -> en dash, floats to 4 significant digits).

    Parameters
    ----------
    v : Any
        A value from ``results.json``: None, bool, int, float, a 2-element interval or anything else.

    Returns
    -------
    str
        En dash for None and non-finite floats, ``yes``/``no`` for bools, ``str`` for ints, ``%.4g`` for
        floats, ``[lo, hi]`` for intervals, ``str(v)`` otherwise.
    """
    if v is None:
        return "\u2013"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "\u2013" if not math.isfinite(v) else f"{v:.4g}"
    if _is_interval(v):
        return "[" + ", ".join(fmt_value(x) for x in v) + "]"
    return str(v)


def key_figures(results: dict) -> list[list[str]]:
    """Top-level numeric metrics (and intervals) of a results dict, as table rows.

    Parameters
    ----------
    results : dict
        A run's ``results.json`` content.

    Returns
    -------
    list of list of str
        ``[key, formatted value]`` per top-level number, bool, None or interval, and per flat mapping of
        numbers (shown as ``k v, k v``); the non-metric keys (experiment, protocol, notes, ...) and
        ``acceptance`` are left out.
    """
    rows = []
    for k, v in results.items():
        if k in _NON_METRIC:
            continue
        if _is_num(v) or isinstance(v, bool) or v is None or _is_interval(v):
            rows.append([k, fmt_value(v)])
        elif isinstance(v, dict) and k != "acceptance" and all(_is_num(x) or x is None for x in v.values()) and v:
            rows.append([k, ", ".join(f"{kk} {fmt_value(x)}" for kk, x in v.items())])
    return rows


def comparison(views: Sequence[RunView]) -> dict[str, Any]:
    """Side-by-side metrics of several runs.

    Parameters
    ----------
    views : sequence of RunView
        The runs to compare, in report order. Runs without results contribute ``None`` values and are
        left out of the choice of common keys.

    Returns
    -------
    dict
        ``metrics``: ``{key: [value per run]}`` for the numeric/bool/interval
        metrics every analysed run has (flattened keys); ``success_rate_tests``:
        for each pair of runs with ``successes`` and ``trials``, whether the
        success rates differ by non-overlapping 95 % Wilson intervals
        (:func:`analysis.stats.success_rates_differ`).
    """
    flat = []
    for v in views:
        if v.results is None:
            flat.append(None)
            continue
        f = flatten_scalars(v.results, skip=_NON_METRIC)
        flat.append({k: x for k, x in f.items() if (_is_num(x) or isinstance(x, bool) or x is None or _is_interval(x))})
    present = [f for f in flat if f is not None]
    common: list[str] = []
    if present:
        keys = set(present[0])
        for f in present[1:]:
            keys &= set(f)
        common = [k for k in present[0] if k in keys]
    metrics = {k: [None if f is None else f.get(k) for f in flat] for k in common}
    tests = []
    for (i, a), (j, b) in itertools.combinations(enumerate(views), 2):
        ra, rb = a.results or {}, b.results or {}
        if all(_is_num(r.get(x)) for r in (ra, rb) for x in ("successes", "trials")):
            tests.append(
                {
                    "a": a.run_id,
                    "b": b.run_id,
                    "a_ci95": list(stats.wilson_interval(ra["successes"], ra["trials"])),
                    "b_ci95": list(stats.wilson_interval(rb["successes"], rb["trials"])),
                    "significant": stats.success_rates_differ(
                        ra["successes"], ra["trials"], rb["successes"], rb["trials"]
                    ),
                }
            )
    return {"run_ids": [v.run_id for v in views], "metrics": metrics, "success_rate_tests": tests}


# --------------------------------------------------------------------------- format helpers


def _md_cell(s: str) -> str:
    return str(s).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def _html_table(rows: Iterable[Sequence[Any]], header: Sequence[Any] | None = None, cell_class=None) -> str:
    out = ["<table>"]
    if header:
        out.append("<thead><tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr></thead>")
    out.append("<tbody>")
    for row in rows:
        cells = []
        for j, c in enumerate(row):
            cls = cell_class(row, j) if cell_class else None
            attr = f' class="{cls}"' if cls else ""
            cells.append(f"<td{attr}>{html.escape(str(c))}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>\n")
    return "".join(out)


def _md_table(rows: Iterable[Sequence[Any]], header: Sequence[Any] | None = None) -> str:
    rows = [list(r) for r in rows]
    if not header:
        width = max((len(r) for r in rows), default=1)
        header = [""] * width
    lines = ["| " + " | ".join(_md_cell(h) for h in header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n\n"


@dataclass
class SectionContext:
    """What a section renderer gets: the run and format-aware building blocks.

    Every helper takes plain text and returns a fragment in ``fmt``, escaped.
    """

    run: RunView
    fmt: str
    base_dir: Path | None = None

    @property
    def results(self) -> dict | None:
        return self.run.results

    @property
    def manifest(self) -> dict:
        return self.run.manifest

    @property
    def figures(self) -> list[Path]:
        return self.run.figures

    def heading(self, text: str, level: int = 3) -> str:
        """A heading of ``text`` at ``level``.

        Parameters
        ----------
        text : str
            Plain heading text (escaped for HTML).
        level : int, optional
            Heading level: ``<hN>`` in HTML, N ``#`` in Markdown. Default 3.

        Returns
        -------
        str
            The heading fragment in :attr:`fmt`.
        """
        if self.fmt == "html":
            return f"<h{level}>{html.escape(text)}</h{level}>\n"
        return f"{'#' * level} {text}\n\n"

    def paragraph(self, text: str, css: str | None = None) -> str:
        """A paragraph of plain ``text``.

        Parameters
        ----------
        text : str
            Plain text (escaped for HTML, written as is in Markdown).
        css : str, optional
            HTML only: the paragraph's ``class`` attribute (e.g. ``"missing"``). Default: no class.

        Returns
        -------
        str
            The paragraph fragment in :attr:`fmt`.
        """
        if self.fmt == "html":
            attr = f' class="{css}"' if css else ""
            return f"<p{attr}>{html.escape(text)}</p>\n"
        return f"{text}\n\n"

    def table(self, rows: Iterable[Sequence[Any]], header: Sequence[Any] | None = None) -> str:
        """A table of ``rows`` (cells converted with ``str`` and escaped).

        Parameters
        ----------
        rows : iterable of sequence
            Table rows, one sequence of cells each.
        header : sequence, optional
            Column headings. Default: none (Markdown gets an empty header row as wide as the widest row).

        Returns
        -------
        str
            The table fragment in :attr:`fmt`.
        """
        return _html_table(rows, header) if self.fmt == "html" else _md_table(rows, header)

    def figure(self, name: str | Path, caption: str | None = None) -> str:
        """A figure of this run by file name (in ``figures/``) or path; a note if it is missing.

        Parameters
        ----------
        name : str or Path
            A bare file name (looked up in the run's ``figures/`` folder) or a path.
        caption : str, optional
            Caption and alt text. Default: the file name.

        Returns
        -------
        str
            HTML: a ``<figure>`` with the PNG embedded as base64. Markdown: an image link relative to
            :attr:`base_dir` (or the path as given when it is None). A "not found" paragraph if the file is missing.
        """
        p = Path(name)
        if not p.is_absolute() and len(p.parts) == 1:
            p = self.run.path / "figures" / p
        caption = caption or p.name
        if not p.is_file():
            return self.paragraph(f"(figure {p.name} not found)", css="missing")
        if self.fmt == "html":
            data = base64.b64encode(p.read_bytes()).decode("ascii")
            return (
                f'<figure><img alt="{html.escape(caption, quote=True)}" '
                f'src="data:image/png;base64,{data}"/>'
                f"<figcaption>{html.escape(caption)}</figcaption></figure>\n"
            )
        return f"![{_md_cell(caption)}]({_link(p, self.base_dir)})\n\n"

    def notes_and_figures(self, notes: Sequence[str] | None, first: Sequence[str | Path] = ()) -> str:
        """The results' notes, then the ``first`` figures in order, then every other figure of the run.

        Parameters
        ----------
        notes : sequence of str or None
            Notes shown first, one paragraph each prefixed with ``Note:``; None shows none.
        first : sequence of str or Path, optional
            Figures (file names or paths; only the file name is used) to show first, in this order.
            Default: none, every figure in file-name order.

        Returns
        -------
        str
            The concatenated fragments in :attr:`fmt`.
        """
        out = [self.paragraph("Note: " + n) for n in (notes or [])]
        names = [Path(f).name for f in first]
        out += [self.figure(n) for n in names]
        out += [self.figure(p.name) for p in self.figures if p.name not in names]
        return "".join(out)


def _link(p: Path, base_dir: Path | None) -> str:
    if base_dir is not None:
        try:
            rel = os.path.relpath(Path(p).resolve(), Path(base_dir).resolve())
        except ValueError:  # other drive on Windows
            rel = str(Path(p).resolve())
    else:
        rel = str(p)
    return Path(rel).as_posix().replace(" ", "%20").replace("(", "%28").replace(")", "%29")


def generic_section(ctx: SectionContext) -> str:
    """Fallback section: every (nested) scalar of results.json in a table, then every figure.

    Parameters
    ----------
    ctx : SectionContext
        The run and output format.

    Returns
    -------
    str
        A "Results (kind)" heading, a metric/value table of the flattened results (without
        ``experiment``; no table when the run has no results) and every figure of the run.
    """
    out = [ctx.heading(f"Results ({ctx.run.kind or 'unknown experiment'})", 3)]
    if ctx.results is not None:
        flat = flatten_scalars(ctx.results)
        flat.pop("experiment", None)
        out.append(ctx.table([[k, fmt_value(v)] for k, v in flat.items()], header=["metric", "value"]))
    for p in ctx.figures:
        out.append(ctx.figure(p.name))
    return "".join(out)


def _section_renderer(kind: str | None, fmt: str):
    if kind:
        try:
            from analysis import experiments

            mod = experiments.get(kind)
        except Exception:
            mod = None
        for name in (f"render_section_{fmt}", "render_section"):  # format-specific first
            fn = getattr(mod, name, None) if mod is not None else None
            if callable(fn):
                return fn
    return generic_section


def _run_body(view: RunView, fmt: str, base_dir: Path | None) -> str:
    ctx = SectionContext(view, fmt, base_dir)
    out = [ctx.heading(f"Run {view.run_id}", 2)]
    summ = manifest_summary(view.manifest)
    out.append(ctx.table([[k.replace("_", " "), fmt_value(v)] for k, v in summ.items()], header=["run", view.run_id]))
    if view.results is None:
        out.append(ctx.paragraph(f"No results: {view.results_error}.", css="missing"))
        for p in view.figures:
            out.append(ctx.figure(p.name))
        out.append(_calibration_section(ctx))
        return "".join(out)

    out.append(ctx.heading("Key figures", 3))
    out.append(ctx.table(key_figures(view.results), header=["metric", "value"]))
    out.append(_verdict(ctx))
    renderer = _section_renderer(view.kind, fmt)
    try:
        out.append(renderer(ctx))
    except Exception as exc:  # a buggy kind renderer must not lose the report
        out.append(
            ctx.paragraph(
                f"(section renderer for {view.kind!r} failed: {type(exc).__name__}: {exc}; "
                "showing the generic section)",
                css="missing",
            )
        )
        out.append(generic_section(ctx))
    out.append(_calibration_section(ctx))
    return "".join(out)


def _calibration_section(ctx: SectionContext) -> str:
    """The calibration section of a run folder holding calibration.json (``benchctl calibrate``)."""
    if not (Path(ctx.run.path) / "calibration.json").is_file():
        return ""
    try:
        from analysis.calibration.report import render_section

        return render_section(ctx)
    except Exception as exc:  # never lose the report
        return ctx.paragraph(f"(calibration section failed: {type(exc).__name__}: {exc})", css="missing")


def _verdict(ctx: SectionContext) -> str:
    acc = (ctx.results or {}).get("acceptance")
    if not isinstance(acc, dict) or "passed" not in acc:
        return ctx.paragraph("Acceptance: no verdict in results.json.")
    passed = bool(acc["passed"])
    word = "PASSED" if passed else "FAILED"
    crit = acc.get("criteria") or []
    rows = [
        [
            c.get("name"),
            fmt_value(c.get("value")),
            c.get("op", ""),
            fmt_value(c.get("threshold")),
            "pass" if c.get("passed") else "FAIL",
        ]
        for c in crit
        if isinstance(c, dict)
    ]
    header = ["criterion", "value", "op", "threshold", "result"]
    if ctx.fmt == "html":
        cls = "pass" if passed else "fail"
        table = (
            _html_table(
                rows, header, cell_class=lambda r, j: ("pass" if r[4] == "pass" else "fail") if j == 4 else None
            )
            if rows
            else ""
        )
        return f'<div class="verdict {cls}">Acceptance: {word}</div>\n{table}'
    out = f"**Acceptance: {word}**\n\n"
    return out + (_md_table(rows, header) if rows else "")


def _comparison_body(views: Sequence[RunView], fmt: str) -> str:
    comp = comparison(views)
    ids = comp["run_ids"]
    rows = [[k] + [fmt_value(x) for x in vals] for k, vals in comp["metrics"].items()]
    if fmt == "html":
        out = ["<h2>Side-by-side comparison</h2>\n"]
        out.append(_html_table(rows, ["metric"] + ids) if rows else "<p>No metrics common to all runs.</p>\n")
    else:
        out = ["## Side-by-side comparison\n\n"]
        out.append(_md_table(rows, ["metric"] + ids) if rows else "No metrics common to all runs.\n\n")
    if not comp["success_rate_tests"]:
        return "".join(out)
    lines = []
    for t in comp["success_rate_tests"]:
        verdict = (
            "differ significantly (95 % Wilson intervals do not overlap)"
            if t["significant"]
            else "do not differ significantly (95 % Wilson intervals overlap)"
        )
        lines.append(
            f"Success rates of {t['a']} {fmt_value(t['a_ci95'])} and {t['b']} {fmt_value(t['b_ci95'])} {verdict}."
        )
    if fmt == "html":
        out += [
            f'<p class="{"sig" if t["significant"] else "nosig"}">{html.escape(line)}</p>\n'
            for t, line in zip(comp["success_rate_tests"], lines)
        ]
    else:
        out += [line + "\n\n" for line in lines]
    return "".join(out)


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#1f2328;line-height:1.4}
table{border-collapse:collapse;margin:.5em 0 1em}th,td{border:1px solid #d0d7de;padding:3px 8px;text-align:left;
vertical-align:top}th{background:#f6f8fa}
.verdict{display:inline-block;padding:4px 12px;border-radius:4px;font-weight:bold;color:#fff;margin:.5em 0}
.verdict.pass,td.pass{background:#1a7f37;color:#fff}.verdict.fail,td.fail{background:#cf222e;color:#fff}
.missing{color:#9a6700;font-style:italic}.sig{font-weight:bold}
figure{margin:1em 0}img{max-width:100%}figcaption{font-size:.85em;color:#57606a}
section{border-top:2px solid #d0d7de;margin-top:2em}
"""


def render(runs: Sequence[Any], fmt: str = "html", *, base_dir: str | Path | None = None) -> str:
    """Render a report of one or several runs.

    Parameters
    ----------
    runs : sequence
        ``RunData``-like objects (``.path``, ``.manifest``) or run folder paths.
    fmt : {"html", "md", "json"}
        Output format.
    base_dir : path, optional
        Markdown only: figure links are made relative to this folder (where the
        report will be written). Default: the run paths as given.

    Returns
    -------
    str
        The report.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown report format {fmt!r}; use one of {', '.join(FORMATS)}")
    views = [r if isinstance(r, RunView) else load_view(r) for r in runs]
    base = Path(base_dir) if base_dir is not None else None

    if fmt == "json":
        doc: dict[str, Any] = {"runs": []}
        for v in views:
            entry = {
                "run_id": v.run_id,
                "path": str(v.path),
                "manifest": manifest_summary(v.manifest),
                "results": v.results,
                "figures": [f"figures/{p.name}" for p in v.figures],
            }
            if v.results_error:
                entry["results_error"] = v.results_error
            doc["runs"].append(entry)
        if len(views) > 1:
            doc["comparison"] = comparison(views)
        return json.dumps(stats.json_safe(doc), indent=2, sort_keys=False, allow_nan=False) + "\n"

    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    title = "benchctl report: " + ", ".join(v.run_id for v in views) if views else "benchctl report"
    parts = []
    from analysis import campaign

    camp = campaign.campaign_folder([v.path for v in views]) if views else None
    if camp is not None:  # the scenarios of one campaign: its table and heat map first
        parts.append(campaign.render_section(camp, fmt, base))
    if len(views) > 1:
        parts.append(_comparison_body(views, fmt))
    bodies = [_run_body(v, fmt, base) for v in views]
    if fmt == "html":
        sections = "".join(f"<section>{b}</section>\n" for b in bodies)
        return (
            '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
            f"<h1>{html.escape(title)}</h1>\n<p>Generated {stamp}, {len(views)} run(s).</p>\n"
            + "".join(parts)
            + (sections or "<p>No runs.</p>\n")
            + "</body></html>\n"
        )
    return (
        f"# {title}\n\nGenerated {stamp}, {len(views)} run(s).\n\n"
        + "".join(parts)
        + ("".join(bodies) if bodies else "No runs.\n")
    )


def write_report(runs: Sequence[Any], out: str | Path, fmt: str | None = None) -> Path:
    """Render and write a report; ``fmt`` defaults from the suffix (.html, .md, .json).

    Parameters
    ----------
    runs : sequence
        ``RunData``-like objects, :class:`RunView` objects or run folder paths.
    out : str or Path
        File to write; its parent folders are created. Markdown figure links are relative to its folder.
    fmt : {"html", "md", "json"}, optional
        Output format. Default: from the suffix of ``out`` (``.md``/``.markdown`` Markdown, ``.json``
        JSON, anything else HTML).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ValueError
        If ``fmt`` is given and is not one of :data:`FORMATS`.
    """
    out = Path(out)
    if fmt is None:
        fmt = {".md": "md", ".markdown": "md", ".json": "json"}.get(out.suffix.lower(), "html")
    text = render(runs, fmt, base_dir=out.parent)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    return out
