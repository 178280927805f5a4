"""What made a results page: one record (for results.json) and one sentence (for report.md).

Every experiment writes `made_with(dirs)` of the datasets its numbers come from into its results
document as ``made_with`` and puts `made_with_text` of it at the top of its report, so a page says
which version and source of gearte, which FMU build and FMUs (their GUIDs, which change with the
physics they carry) and whether the run-to-run scatter was on.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

from cosim import dataset as cds


def source_commit() -> str | None:
    """The checkout's git commit (short), with ``+changes`` when the tracked sources differ from it;
    None when not run from a checkout (a wheel)."""
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=here, timeout=10).stdout.strip()
        if not commit:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "fmu_src", "cosim",
                                "classifier", "gearte"], capture_output=True, text=True, cwd=here.parent,
                               timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+changes" if dirty else "")


#: the build of recordings made by no FMU (a scenario function's stand-in, an import)
NO_FMU = "no FMU"


def _build_of(m: dict) -> str:
    """The FMU build a manifest or a recording's meta records; one from before builds were recorded
    that names FMUs was made by the pythonfmu build (the only one then)."""
    if m.get("fmu_build"):
        return str(m["fmu_build"])
    return "pythonfmu" if m.get("fmu_guids") else NO_FMU


def _run_scatter_of(entry: dict) -> bool:
    """Whether a recording (a manifest entry or a recording's meta) ran with the run-to-run scatter."""
    return bool((entry.get("params") or {}).get("run_scatter", cds.DEFAULT_RUN_SCATTER))


def _collect(sources) -> dict:
    """The record of `sources`: (a manifest or a recording's meta, the run-to-run scatter of each of its
    recordings) pairs."""
    versions, builds, scatter = set(), set(), set()
    guids: dict[str, set[str]] = {}
    n = 0
    for m, flags in sources:
        if m.get("project_version"):
            versions.add(str(m["project_version"]))
        builds.add(_build_of(m))
        for name, g in (m.get("fmu_guids") or {}).items():
            guids.setdefault(name, set()).add(str(g))
        scatter.update(flags)
        n += len(flags)
    return {"gearte_version": ", ".join(sorted(versions)) or None, "source_commit": source_commit(),
            "fmu_build": ", ".join(sorted(builds)) or None,
            "fmu_guids": {k: sorted(v) for k, v in sorted(guids.items())},
            "run_scatter": "mixed" if len(scatter) > 1 else ("on" if scatter == {True} else "off"),
            "n_recordings": n}


def made_with(data_dirs) -> dict:
    """What made the recordings in `data_dirs` (dataset folders): from their manifests the gearte
    version, the FMU build(s) and the FMUs' GUIDs, from their finished scenarios whether the run-to-run
    scatter was on (``"on"``, ``"off"`` or ``"mixed"``), and the source commit of this checkout."""
    sources = []
    for d in data_dirs:
        m = cds.read_manifest(d)
        sources.append((m, [_run_scatter_of(e) for e in m.get("scenarios", []) if e.get("status") == "done"]))
    return _collect(sources)


def made_with_metas(metas) -> dict:
    """`made_with` of recordings given by their meta (a scenario file's ``meta_json``), for results made
    without a dataset folder."""
    return _collect((m, [_run_scatter_of(m)]) for m in metas)


def made_with_text(rec: dict | None) -> str:
    """One sentence of `made_with`'s record for a report's head."""
    if not rec:
        return "Made with: not recorded (a results document older than this record)."
    gp = ", ".join(rec["fmu_guids"].get("GearPair", []))
    fmus = (f"the {rec['fmu_build']} FMUs (GearPair FMU {gp or '?'})" if rec["fmu_build"] != NO_FMU
            else "no FMU (a scenario function's recordings)")
    return (f"Made with gearte {rec['gearte_version'] or '?'} (source {rec['source_commit'] or 'not a checkout'}), "
            f"{fmus}, run-to-run scatter {rec['run_scatter']}; {rec['n_recordings']} recordings.")
