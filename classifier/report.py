"""Experiment reports: report.md (ours beside the paper's numbers), training curves, confusion matrices.

`write_report(doc, out)` takes the `results.json` object written by `classifier.experiments` and
writes `report.md`, `curves_<split>.png` (validation / training accuracy per epoch, like the paper's
Figures 19, 29, 32) and `confusion_<split>.png` (confusion matrices summed over seeds, row-normalised,
like Figures 20, 21, 30, 31, 33, 34). Matplotlib with the Agg backend; nothing is shown.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from classifier.metrics import fmt_pm
from classifier.provenance import made_with_text
from cosim import doc_url

SPLIT_TEXT = {
    "paper": "`paper` split (windows every 100 samples, shuffled, 5:3:2: overlapping windows in train and test)",
    "blocked": "`blocked` split (each recording cut 50/30/20 % in time before windowing: no shared samples)",
    "by-scenario": "`by-scenario` split (whole scenarios held out)",
    "by-specimen": "`by-specimen` split (train and test on different physical pinions of each class; the test pinion rotates over the repeats)",
}
AGREE_PP = 2.0


def display_path(path: str) -> str:
    """A dataset path as a report names it: relative to the checkout (``build/datasets/table5``), also
    for a results.json written with an absolute path by an older version."""
    p = str(path)
    if not p.startswith("/"):
        return p
    from pathlib import PurePosixPath

    parts = PurePosixPath(p).parts
    if "build" in parts:   # <checkout>/build/... -> build/...
        return str(PurePosixPath(*parts[len(parts) - 1 - parts[::-1].index("build"):]))
    root = Path(__file__).resolve().parents[1]
    try:
        return Path(p).resolve().relative_to(root).as_posix()
    except ValueError:
        return p


def _conditions(doc: dict) -> list[str]:
    seen = []
    for r in doc["results"]:
        if r["condition"] not in seen:
            seen.append(r["condition"])
    return seen


def _signals(doc: dict) -> list[tuple[str, str]]:
    seen = []
    for r in doc["results"]:
        key = (r["role"], r["signal"])
        if key not in seen:
            seen.append(key)
    return seen


def _splits(doc: dict) -> list[str]:
    seen = []
    for r in doc["results"]:
        if r["split"] not in seen:
            seen.append(r["split"])
    return seen


def _find(doc: dict, condition: str, signal: str, split: str) -> dict | None:
    for r in doc["results"]:
        if r["condition"] == condition and r["signal"] == signal and r["split"] == split:
            return r
    return None


def _mean_gap(doc: dict, conds, signal: str, split_a: str, split_b: str) -> float | None:
    """Mean accuracy of ``split_a`` minus ``split_b`` (pp) over the conditions where both were trained
    on ``signal``; None when there are none."""
    gaps = []
    for c in conds:
        a, b = _find(doc, c, signal, split_a), _find(doc, c, signal, split_b)
        if a and b and a.get("history") is not None:
            gaps.append(a["accuracy_mean"] - b["accuracy_mean"])
    return float(np.mean(gaps)) if gaps else None


def _paper_accuracy(doc: dict, condition: str, role: str):
    return doc.get("paper_results", {}).get(condition, {}).get(role)


def accuracy_table(doc: dict) -> str:
    """Markdown table: one column per condition; per signal a row for the paper and one per split."""
    conds = _conditions(doc)
    lines = ["| signal | numbers | " + " | ".join(conds) + " |",
             "|---|---|" + "---|" * len(conds)]
    role_text = {"te": "TE", "vibration": "vibration"}
    for role, signal in _signals(doc):
        paper_vals = [_paper_accuracy(doc, c, role) for c in conds]
        name = f"{role_text.get(role, role)} (`{signal}`)"
        lines.append(f"| {name} | paper | " +
                     " | ".join("—" if v is None else f"{v:.2f}" for v in paper_vals) + " |")
        for split in _splits(doc):
            cells = []
            for c in conds:
                r = _find(doc, c, signal, split)
                cells.append("—" if r is None else fmt_pm(r["accuracy_mean"], r["accuracy_std"], r["repeats"]))
            lines.append(f"| | ours, `{split}` split | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def f1_table(doc: dict, split: str) -> str:
    """Per-class F1 (%) for one split, one row per condition x signal."""
    classes = doc["results"][0]["classes"]
    lines = ["| condition | signal | " + " | ".join(classes) + " | macro F1 |",
             "|---|---|" + "---|" * (len(classes) + 1)]
    for r in doc["results"]:
        if r["split"] != split:
            continue
        cells = [fmt_pm(r["per_class_f1"][c]["f1_mean"], r["per_class_f1"][c]["f1_std"], r["repeats"])
                 for c in classes]
        lines.append(f"| {r['condition']} | `{r['signal']}` | " + " | ".join(cells) +
                     f" | {fmt_pm(r['macro_f1_mean'], r['macro_f1_std'], r['repeats'])} |")
    return "\n".join(lines)


def comparison_notes(doc: dict) -> list[str]:
    """Where our numbers agree with the paper's and where not, with the reasons that apply."""
    notes = []
    conds = _conditions(doc)
    splits = _splits(doc)
    tol = AGREE_PP
    for role, signal in _signals(doc):
        agree, differ = [], []
        for c in conds:
            s = _paper_accuracy(doc, c, role)
            r = _find(doc, c, signal, "paper") or _find(doc, c, signal, splits[0])
            if s is None or r is None:
                continue
            d = r["accuracy_mean"] - s
            band = max(tol, 2 * r["accuracy_std"])
            (agree if abs(d) <= band else differ).append(f"{c} ({r['accuracy_mean']:.1f} vs {s:.2f})")
        if agree:
            notes.append(f"`{signal}` with the paper's own protocol (`paper` split) agrees with the paper "
                         f"within {tol:g} pp (or 2 std) at: {', '.join(agree)}.")
        if differ:
            notes.append(f"`{signal}` (`paper` split) differs from the paper at: {', '.join(differ)}.")
    # TE against vibration, per split
    te = [s for r, s in _signals(doc) if r == "te"]
    vib = [s for r, s in _signals(doc) if r == "vibration"]
    for split in splits:
        for t, v in zip(te, vib):
            wins, total, margins = 0, 0, []
            for c in conds:
                a, b = _find(doc, c, t, split), _find(doc, c, v, split)
                if a and b:
                    total += 1
                    margins.append(a["accuracy_mean"] - b["accuracy_mean"])
                    wins += margins[-1] >= 0
            if total:
                notes.append(f"`{split}` split: `{t}` ≥ `{v}` in {wins} of {total} conditions "
                             f"(TE − vibration: {', '.join(f'{m:+.1f}' for m in margins)} pp); the paper "
                             f"has TE ahead in every condition.")
    # leakage
    if "paper" in splits and "blocked" in splits:
        for role, signal in _signals(doc):
            g = _mean_gap(doc, conds, signal, "paper", "blocked")
            if g is not None:
                if g > tol:
                    why = ("the `paper` split scores higher: its test windows overlap training windows "
                           "(step 100 < window), so part of its test set is memorised signal")
                elif g < -tol:
                    why = ("the `blocked` split scores higher, which leakage cannot explain: on a nearly "
                           "periodic simulated signal every time block repeats the same waveforms, so "
                           "the gap reflects the training sets (consecutive windows in `blocked`, "
                           "spread-out ones in `paper`) and seed scatter")
                else:
                    why = ("the two splits agree: on these recordings the overlap does not inflate the "
                           "score (a periodic, stationary signal looks alike in every time block)")
                notes.append(f"`{signal}`: `paper` − `blocked` = {g:+.1f} pp on average; {why}.")
    # specimen against fault
    if "paper" in splits and "by-specimen" in splits:
        for role, signal in _signals(doc):
            g = _mean_gap(doc, conds, signal, "paper", "by-specimen")
            if g is not None:
                why = ("the network recognises the physical pinions (and mountings) it was trained on; on "
                       "a pinion it never saw, only what the fault itself changes can help"
                       if g > tol else "the pinions it trained on do not help it: what it learnt carries "
                       "over to an unseen pinion of the same class")
                notes.append(f"`{signal}`: `paper` − `by-specimen` = {g:+.1f} pp on average; {why}.")
    label_key = doc.get("spec", {}).get("label_key", "fault_class")
    if label_key != "fault_class":
        n = len(doc["results"][0]["classes"]) if doc["results"] else 0
        best = max((r["accuracy_mean"] for r in doc["results"]), default=0.0)
        notes.append(f"Specimen control: the classes are `{label_key}` values, all healthy; chance is "
                     f"{100 / max(n, 1):.0f} %. The best accuracy here is {best:.1f} %: "
                     + ("well above chance, so a protocol like the paper's (one pinion per class) can score "
                        "high on specimens alone." if best > 100 / max(n, 1) + 2 * tol else
                        "at chance, so the specimens alone do not separate under this protocol."))
    for r in doc["results"]:
        if r.get("flat_recordings") and r["split"] == splits[0]:
            n = len(r["classes"])
            notes.append(f"WARNING: `{r['signal']}` is constant in {len(r['flat_recordings'])} recording(s) "
                         f"of condition {r['condition']} ({', '.join(r['flat_recordings'][:3])}"
                         f"{', …' if len(r['flat_recordings']) > 3 else ''}): nothing to learn there, "
                         f"the network can only guess (chance {100 / n:.0f} %). In the simulation an "
                         f"unloaded pair (0 N·m, no drag) has no mesh force, hence no TE ripple and no "
                         f"vibration.")
    if doc.get("quick"):
        sp = doc["spec"]
        notes.append(f"This is a `--quick` run (short recordings, {sp['windows_per_class']} windows per class, "
                     f"{sp['epochs']} epochs at lr {sp['lr']:g}, {sp['repeats']} seed(s)): it checks the "
                     f"pipeline, its numbers are not a replication.")
    sim = str(doc.get("dataset", {}).get("simulator", ""))
    if "synthetic" in sim:
        notes.append("The dataset came from `cosim.batch:synthetic_rig`, an analytic stand-in, not the "
                     "physics: the numbers say nothing about the paper's claim.")
    scatter = (doc.get("made_with") or {}).get("run_scatter")
    specimens = ("generalisation to another physical gear is what the `by-specimen` split (train and test "
                 "on different pinions) measures" if "by-specimen" in splits else
                 "generalisation to another physical gear (the paper's classes are different pinions, "
                 "re-mounted) needs scenarios that differ physically (grid keys pinion_specimen, mounting) "
                 "and the `by-specimen` split")
    if scatter == "on":
        notes.append("Caveat for every split here: within one recording the signal is nearly periodic (one "
                     "pinion revolution, modulated by the gear's; the run-to-run scatter adds sensor noise and "
                     "speed, brake and friction draws, not other waveforms), so a test window from a later "
                     "time block shows waveforms the network saw in training. `blocked` removes shared "
                     f"samples, not this; {specimens}.")
    else:
        notes.append("Caveat for every split here: the simulated recordings are deterministic and nearly "
                     "periodic (one pinion revolution, modulated by the gear's), so a test window from a "
                     "later time block shows waveforms the network saw in training, only with fresh noise. "
                     f"`blocked` removes shared samples, not this; {specimens}.")
    from classifier.paper import PAPER_NOTES

    if doc["experiment"] in PAPER_NOTES:
        notes.append(PAPER_NOTES[doc["experiment"]])
    notes.append("Why numbers can differ from the paper at all: our data are simulated (the paper's "
                 "Tables 6-7 are measured on a real rig; the twin carries the gears' ISO 1328 errors, the "
                 "mountings, the encoders, the housing accelerometer and the run-to-run scatter, "
                 f"{doc_url('physics.md')}, but its planar model has no misalignment or lead error, and no wear); "
                 "the paper does not say how its noise power was defined (we use the zero-mean signal "
                 "power) nor give severities and loads for Table 5; the paper reports one run, we report "
                 "mean ± std over seeds.")
    return notes


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def curves_figure(doc: dict, split: str):
    """Training curves of the first seed per signal (a matplotlib Figure, not saved). Titles wrap to
    the figure's width and the layout is constrained, so no title is clipped."""
    plt = _pyplot()
    sigs = _signals(doc)
    fig, axes = plt.subplots(1, len(sigs), figsize=(4.2 * len(sigs), 3.4), squeeze=False, sharey=True,
                             layout="constrained")
    for ax, (role, signal) in zip(axes[0], sigs):
        for c in _conditions(doc):
            r = _find(doc, c, signal, split)
            if r is None or not r.get("history"):
                continue
            h = r["history"]
            ep = np.arange(1, len(h["val_acc"]) + 1)
            line, = ax.plot(ep, h["val_acc"], label=f"{c} (val)")
            ax.plot(ep, h["train_acc"], ls="--", lw=0.8, color=line.get_color())
        ax.set_title(f"{role}: {signal}", fontsize=9, wrap=True)
        ax.set_xlabel("epoch")
        ax.set_ylim(0, 102)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    axes[0][0].set_ylabel("accuracy (%)")
    fig.suptitle(f"{doc['title']} — {split} split, first seed (solid: validation, dashed: training)",
                 fontsize=9, wrap=True)
    return fig


def confusion_figure(doc: dict, split: str):
    """Confusion matrices (% of the true class) per signal and condition (a Figure, not saved);
    titles wrapped, layout constrained, as `curves_figure`."""
    plt = _pyplot()
    sigs, conds = _signals(doc), _conditions(doc)
    classes = doc["results"][0]["classes"]
    n = len(classes)
    fig, axes = plt.subplots(len(sigs), len(conds), figsize=(2.1 * len(conds) + 1.2, 2.1 * len(sigs) + 0.6),
                             squeeze=False, layout="constrained")
    for i, (role, signal) in enumerate(sigs):
        for j, c in enumerate(conds):
            ax = axes[i][j]
            r = _find(doc, c, signal, split)
            ax.set_xticks(range(n))
            ax.set_yticks(range(n))
            ax.set_xticklabels(range(n), fontsize=6)
            ax.set_yticklabels(range(n), fontsize=6)
            if r is None:
                ax.axis("off")
                continue
            cm = np.asarray(r["confusion_sum"], dtype=float)
            pct = 100 * cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)
            ax.imshow(pct, vmin=0, vmax=100, cmap="Blues")
            for a in range(n):
                for b in range(n):
                    if pct[a, b] >= 0.5:
                        ax.text(b, a, f"{pct[a, b]:.0f}", ha="center", va="center", fontsize=6,
                                color="white" if pct[a, b] > 60 else "black")
            ax.set_title(f"{signal} · {c}\n{r['accuracy_mean']:.1f} %", fontsize=7, wrap=True)
            if j == 0:
                ax.set_ylabel("true", fontsize=7)
            if i == len(sigs) - 1:
                ax.set_xlabel("predicted", fontsize=7)
    legend = ", ".join(f"{k} {c}" for k, c in enumerate(classes))
    fig.suptitle(f"{doc['experiment']} — {split} split — confusion (% of true class; {legend})", fontsize=8,
                 wrap=True)
    return fig


def _save(fig, path: Path) -> None:
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)


def write_report(doc: dict, out: str | Path, figures: bool = True) -> Path:
    """Write report.md (and the PNG figures) for a results.json object into `out`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    splits = _splits(doc)
    figs = []
    if figures:
        for split in splits:
            _save(curves_figure(doc, split), out / f"curves_{split}.png")
            _save(confusion_figure(doc, split), out / f"confusion_{split}.png")
            figs += [f"curves_{split}.png", f"confusion_{split}.png"]
    spec = doc["spec"]
    tc = doc["train_config"]
    ds = doc["dataset"]
    classes = doc["results"][0]["classes"] if doc["results"] else []
    cmd = doc.get("command") or f"gear-classify experiment {doc['experiment']} --out OUT"
    L = [f"# {doc['title']}{' (quick run)' if doc['quick'] else ''}", ""]
    L.append(f"Written by `{cmd}` on {doc['created_utc']} in {doc['seconds']['total']:.0f} s "
             f"(dataset {doc['seconds']['data']:.0f} s) with {doc.get('jobs', 1)} job(s) of {doc.get('torch_threads')} torch thread(s). "
             f"Numbers: test-split accuracy in %, mean ± standard deviation over "
             f"{spec['repeats']} seed(s); the paper's numbers (Wang et al. 2025) beside ours.")
    L.append("")
    L.append(made_with_text(doc.get("made_with")))
    L.append("")
    L.append("## Accuracy: ours beside the paper's")
    L.append("")
    L.append(accuracy_table(doc))
    L.append("")
    for s in splits:
        L.append(f"- {SPLIT_TEXT.get(s, s)}")
    L.append("")
    L.append("## Where we agree, where we do not, and why")
    L.append("")
    L += [f"- {n}" for n in comparison_notes(doc)]
    L.append("")
    L.append("## Setup")
    L.append("")
    L.append(f"- Classes (label order as in the paper): {', '.join(f'{i} {c}' for i, c in enumerate(classes))}.")
    L.append(f"- Signals: {', '.join(f'{r}: `{s}`' for r, s in spec['signals'])} ({doc_url('classifier.md')}).")
    L.append(f"- Windows: {spec['windows_per_class']} per class, step {spec['step']} samples; window lengths "
             f"per condition: " + "; ".join(sorted({f"{r['condition']} `{r['signal']}` {r['window']}"
                                                    for r in doc['results']})) + ".")
    L.append(f"- Network: the paper's Table 4 ({doc_url('classifier.md')}). Training: Adam lr {tc['lr']}, batch "
             f"{tc['batch_size']}, {tc['epochs']} epochs, dropout 0.1, L2 {tc['l2']} "
             f"({tc['l2_mode']}), best-validation checkpoint; seeds {tc['seed']}…{tc['seed'] + spec['repeats'] - 1}.")
    if spec.get("note"):
        L.append(f"- Conditions: {spec['note']}.")
    if any(r.get("snr_db") is not None for r in doc["results"]):
        L.append(f"- Noise: Gaussian, added to each whole recording before windowing, power = P_signal / "
                 f"10^(SNR/10) with P_signal of the {spec.get('noise_reference', 'zero-mean')} signal.")
    L.append(f"- Normalisation: one mean and standard deviation from the training windows only.")
    L.append(f"- Dataset: `{display_path(ds['path'])}` ({ds['n_scenarios']} scenarios, sha256 {ds['sha256'][:16]}…; "
             f"{ds['simulator']}). Grid: `{json.dumps(spec['grid'])}`.")
    L.append("")
    if figs:
        L.append("## Figures")
        L.append("")
        for f in figs:
            kind = "Training curves" if f.startswith("curves") else "Confusion matrices"
            L.append(f"{kind}, {f.split('_', 1)[1][:-4]} split:")
            L.append("")
            L.append(f"![{f}]({f})")
            L.append("")
    L.append("## Per-class F1 (%)")
    L.append("")
    for s in splits:
        L.append(f"{s} split:")
        L.append("")
        L.append(f1_table(doc, s))
        L.append("")
    L.append("## Reproduce")
    L.append("")
    L.append("```bash")
    L.append(cmd)
    L.append("```")
    L.append("")
    L.append("`results.json` beside this file holds every number, curve and confusion matrix.")
    path = out / "report.md"
    path.write_text("\n".join(L) + "\n")
    return path
