"""The report files of an analysis: report.md, report.json, summary.csv and the figures."""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from core.atomic import new_folder, write_json
from core.commands import CommandError
from core.provenance import software
from core.trial_schema import BIDS_VERSION

from .quality import markdown as quality_markdown
from .result import AnalysisResult
from .wording import COVERAGE, FORMATS, data_label, fmt


def _effect_text(e: dict) -> str:
    if not e.get("test"):
        return f"no test of an m effect ({e.get('note')})"
    df = (f"{e['epsilon'] * e['df1']:.2f}, {e['epsilon'] * e['df2']:.2f}" if e["epsilon"] < 1
          else f"{e['df1']}, {e['df2']}")
    return f"{e['test']}: F({df}) = {e['F']:.2f}, {_p(e['p'])}"


def _p(p: float) -> str:
    """A p-value as APA writes it: 'p < .001' or 'p = .042'."""
    return "p < .001" if p < 0.001 else "p = " + f"{p:.3f}".lstrip("0")




METHOD_NOTE = (
    "**How the curve was found, and what it is not.** Sessions here ran the adaptive design, which shows each "
    "participant levels chosen from their own reaction times: a level's mean is over whoever was shown it, so no "
    "curve is fitted through the levels' means. Each subject's own polynomial is fitted by least squares to their "
    "correct trials, and the group's curve is the mean of those curves; its lowest point's confidence set is the "
    "slope's test over the subjects' own slopes (its coverage of the true lowest point is measured in STATISTICS.md, "
    "benchmarks/stat_adaptive_analysis.py). The level mix differs from the paper's (nine levels, each shown "
    "equally often): the lowest point found here is not directly comparable with the paper's m = 0.821898.")


def _answer_line(r: dict) -> str:
    """The study's answer in words, or why there is none."""
    q, b, a, e = r["quartic"], r["bootstrap"], r["answer"], r["effect"]
    curve = "quartic" if q["degree"] == 4 else f"degree-{q['degree']} polynomial"
    if q["saturated"]:
        return (f"No answer: the {curve} has as many coefficients as there are levels ({q['n_levels']}), so it "
                f"interpolates the level means; no test is possible and its lowest point (m = {fmt(q['best_m'])}) is "
                f"not an estimate. Test at least {q['degree'] + 2} levels (the paper: 9).")
    d = a["digits"]
    lo, hi = q["tested_range"]
    if a["best_m"] is None:
        return (f"**No evidence that RT depends on m** ({_effect_text(e)}): no best m is named. The fitted {curve} is "
                f"lowest at m = {fmt(q['best_m'], d)}, but its confidence set [{fmt(a['ci_low'], d)}, "
                f"{fmt(a['ci_high'], d)}] "
                f"is no answer without an effect. The paper found m = {r['paper_best_m']}.")
    edge = ""
    if a["reaches_low"] or a["reaches_high"]:
        ends = [fmt(x, 1) for x, hit in ((lo, a["reaches_low"]), (hi, a["reaches_high"])) if hit]
        edge = (f" The set reaches the end of the tested range at m = {' and '.join(ends)}: the minimum may lie at or "
                "beyond it.")
    where = "at an end of the tested range" if q["best_on_boundary"] else "inside the tested range"
    paper = "inside" if a["paper_in_set"] else "outside"
    return (f"RT depends on m ({_effect_text(e)}). The fitted {curve} is lowest at **m = {fmt(q['best_m'], d)}** "
            f"({r['levels']['scale']} m) "
            f"({where} [{fmt(lo, 1)}, {fmt(hi, 1)}]), predicted RT {fmt(q['best_rt'], 3)} s; confidence set of the "
            f"lowest point [{fmt(a['ci_low'], d)}, {fmt(a['ci_high'], d)}] ({COVERAGE}; "
            f"{b['set_method']})."
            f"{edge} The paper's m = {r['paper_best_m']} lies {paper} it.")


def _scale_lines(r: dict) -> list[str]:
    """Which m the report's levels are, the nominal -> achieved table, and the best m on the other
    scale where it lies farther off than the confidence set's half-width."""
    lv, a = r["levels"], r["answer"]
    scale = ("Levels are **nominal** m: what each trial asked for (`--level achieved` fits the m its stimuli "
             "achieved)." if lv["scale"] == "nominal" else
             "Levels are **achieved** m: what each level's stimuli achieved, the mean over its targets "
             "(`--level achieved`); the nominal m each trial asked for is in the table.")
    lines = [scale, ""]
    if lv["achieved"]:
        lines += ["Nominal -> achieved m (what the targets' stimuli achieved; median and range over targets):", "",
                  "| nominal m | achieved m: median | range | targets |", "|---|---|---|---|"]
        lines += [f"| {fmt(x['nominal'], 1)} | {x['median']:+.2f} | {x['low']:+.2f} to {x['high']:+.2f} | "
                  f"{x['targets']} |" for x in lv["achieved"]] + [""]
    other = a.get("other_scale")
    if other and other["differs"]:
        lines += [f"On the {other['scale']} scale the best m reads m = {fmt(other['best_m'], a['digits'])} (through "
                  "the medians above), farther from it than half the confidence set's width.", ""]
    return lines


def _worth(b: dict) -> list[str]:
    lines = []
    for key, what in (("delta_vs_0", "m = 0 (the walker as recorded)"), ("delta_vs_paper", "the paper's m")):
        dlt = b.get(key)
        if dlt is not None:
            lines.append(f"- RT at the best m minus RT at {what}: {1000 * dlt['rt_s']:+.0f} ms "
                         f"[{1000 * dlt['ci_low']:+.0f}, {1000 * dlt['ci_high']:+.0f}]")
    lines.append(f"- resamples whose own curve is lowest at an end of the range: {100 * b['share_on_boundary']:.1f} %")
    if b["dropped"]:
        lines.append(f"- {b['dropped']} of {b['drawn']} resamples dropped: they drew no subject with a correct trial "
                     "at some level, so that level had no mean in them")
    if b["pieces"] > 1:
        lines.append(f"- the confidence set is {b['pieces']} separate stretches; the interval given is their hull")
    return lines


def markdown(result: AnalysisResult) -> str:
    """report.md."""
    r = result.as_dict()
    label = data_label(r)
    lines = ([f"**{label}**", ""] if label else []) + [
        "# Gait search: which exaggeration is recognised fastest", "",
        f"Sessions fitted: {r['sessions']} ({r['simulated_sessions']} simulated) from {len(r['subjects'])} subjects "
        f"({', '.join(r['subjects'])}), folder `{r['input']['folder']}`; found {r['sessions_found']} "
        f"({r['simulated_sessions_found']} simulated).", "",
        "## Answer", "", _answer_line(r), "",
    ]
    for section in (_answer_notes, _per_subject, _level_table, _quartic, _robustness, _data):
        lines += section(r)
    return "\n".join(lines) + "\n"


def _answer_notes(r: dict) -> list[str]:
    """What qualifies the answer: its scale, sessions at chance, levels left out, what the lowest point is worth."""
    q = r["quartic"]
    lines = []
    if r.get("method") == "subject curves":
        lines += [METHOD_NOTE, ""]
    lines += _scale_lines(r)
    chance = [x for x in r.get("session_quality", []) if x["at_chance"]]
    if chance:
        lines += ["Sessions at chance (first clicks on the target no more often than one figure in "
                  f"{round(1 / chance[0]['chance'])}; fitted, see \"Data quality per session\"): " + ", ".join(
                      f"sub-{x['subject']}/ses-{x['session']} ({x['accuracy']:.2f}, p = {x['p_above_chance']:.2g})"
                      for x in chance) + ".", ""]
    if q["note"]:
        lines += [f"Note: {q['note']}.", ""]
    if r["levels"]["missing"]:
        lines += [f"Missing levels (planned, no trials; nominal m): "
                  f"{', '.join(fmt(x, 1) for x in r['levels']['missing'])}.", ""]
    rule = "" if r.get("method") == "subject curves" else \
        " (a level needs at least 3 correct trials, from at least half the subjects)"
    for dl in r["levels"]["dropped"]:
        lines += [f"Level m = {fmt(dl['m'], 1)} left out of the fit: {dl['why']}{rule}; the tested range is "
                  f"[{fmt(q['tested_range'][0], 1)}, {fmt(q['tested_range'][1], 1)}].", ""]
    if r["bootstrap"] is not None and r["answer"]["best_m"] is not None:  # no effect size without an effect
        lines += [f"What the lowest point is worth ({100 * r['bootstrap']['level']:.0f} % limits, the "
                  f"widest over every "
                  "m of the confidence set, so they carry the best m's having been chosen from the same data; their "
                  "coverage in STATISTICS.md):", ""] + _worth(r["bootstrap"]) + [""]
    if r["answer"].get("accuracy_peak_m") is not None:
        lines += [f"Accuracy, its own estimate: first clicks on the target are most frequent at m = "
                  f"{fmt(r['answer']['accuracy_peak_m'], 2)} (a quadratic through the levels' accuracies, weighted by "
                  "their trials). RT is fitted on correct first clicks only: where accuracy is low, the RT mean holds "
                  "few trials and weighs little.", ""]
    return lines


def _per_subject(r: dict) -> list[str]:
    """Each subject's own curve and whether subjects differ."""
    q = r["quartic"]
    lines = []
    subs = [s for s in r["per_subject"] if s["best_m"] is not None]
    if subs:
        inner = sum(bool(s["interior"]) for s in subs)
        sd = r["subjects_differ"]
        if sd.get("p") is None:
            differ = f"Whether subjects differ in how RT depends on m cannot be tested here ({sd.get('note')})."
        elif sd["evidence"]:
            differ = (f"Subjects differ in how RT depends on m ({sd['test']}: F({sd['df1']}, {sd['df2']}) = "
                      f"{sd['F']:.2f}, {_p(sd['p'])}), so their own lowest points may differ too.")
        else:
            differ = (f"No evidence that subjects differ in how RT depends on m ({sd['test']}: F({sd['df1']}, "
                      f"{sd['df2']}) = {sd['F']:.2f}, {_p(sd['p'])}): the spread of their own lowest points below is "
                      "what their trials' noise gives, and the data cannot tell individual minima apart.")
        lines += [f"Each subject's own {q['degree']}-degree curve, on its own trials: lowest inside the "
                  f"range for {inner} "
                  f"of {len(subs)}. {differ} Each subject's 95 % set says how little one subject's trials fix it.", "",
                  "| subject | levels | lowest at m | 95 % set | inside the range |", "|---|---|---|---|---|"]
        lines += [f"| {s['subject']} | {s['levels']} | {fmt(s['best_m'], 2)} | [{fmt(s['ci_low'], 1)}, "
                  f"{fmt(s['ci_high'], 1)}] | {'yes' if s['interior'] else 'no (an end)'} |" for s in subs] + [""]
    return lines


def _level_table(r: dict) -> list[str]:
    """Mean RT per level, with what each level kept and left out."""
    lines = []
    weighed = ("The curve is not fitted through these means (each subject's own curve is fitted to their trials): "
               "they describe the data, each over whoever was shown the level." if r.get("method") == "subject curves"
               else "Levels are weighed in the fit by their correct trials.")
    lines += ["## Mean RT per level (correct first clicks)", "",
              f"{weighed} Accuracy beside RT: a level with few correct "
              "first clicks is fast only for the trials a participant got right.", "",
              f"| m ({r['levels']['scale']}) | mean RT s | SE s | subjects | correct RT trials | mean RT s, all "
              "trials | accuracy | main trials: "
              "correct / wrong / timed out | in the fit |", "|---|---|---|---|---|---|---|---|---|"]
    for p in r["per_level"]:
        outliers = p["n_correct"] - p["n_trials"]  # correct first clicks the outlier rule left out (or without an RT)
        counted = f"{p['n_trials']}" + (f" ({p['n_correct']} correct, {outliers} left out as outliers)" if outliers > 0
                                        else "")
        lines.append(f"| {fmt(p['m'], 1)} | {fmt(p['mean_rt'])} | {fmt(p['se'])} | {p['n_subjects']} | {counted} | "
                     f"{fmt(p['mean_rt_all'])} | {fmt(p['accuracy'])} | {p['n_correct']} / {p['n_wrong']} / "
                     f"{p['n_timed_out']} | {'yes' if p['fitted'] else 'no (left out, above)'} |")
    return lines


def _quartic(r: dict) -> list[str]:
    """The quartic on the level means, its critical points, and the all-trials fit."""
    q = r["quartic"]
    lines = []
    if r.get("method") == "subject curves":
        lines += ["", f"## The group curve (the mean of the subjects' own degree-{q['degree']} curves, each least "
                      "squares on its own correct trials)", "",
                  f"Subjects = {len(r['per_subject'])}, levels = {q['n_levels']}; SEs and limits by Student's t over "
                  "the subjects' own coefficients.", ""]
    else:
        lines += ["", "## The quartic (WLS on the level means, weighted by their correct trials)", "",
                  f"R² = {fmt(q['r2'])}, levels = {q['n_levels']}.", ""]
    lines += ["| term | coefficient | SE | 95 % CI | p |", "|---|---|---|---|---|"]
    for k, c in enumerate(q["coef"]):
        lines.append(f"| m^{k} | {fmt(c, 6)} | {fmt(q['se'][k], 6)} | [{fmt(q['ci_low'][k], 6)}, "
                     f"{fmt(q['ci_high'][k], 6)}] | "
                     f"{fmt(q['pvalues'][k])} |")
    lines += ["", "Critical points: " + ("; ".join(f"{c['kind']} at m = {fmt(c['m'])} (RT {fmt(c['rt'])} s"
                                                  f"{'' if c['in_range'] else ', outside the range'})"
                                                  for c in q["critical_points"]) or "none") + ".", ""]
    qa = r["quartic_all_trials"]
    lines += [f"All trials (RT to the click on the target, first click right or wrong): lowest at m = "
              f"{fmt(qa['best_m'])}.", ""]
    return lines


def _robustness(r: dict) -> list[str]:
    """The mixed model and the degree sensitivity."""
    mm = r["mixed_model"]
    lines = []
    lines += ["## Robustness", "", "Mixed model, log RT ~ polynomial in m, random intercept per subject (MixedLM): "]
    if mm["fitted"]:
        lines[-1] += (f"lowest at m = {fmt(mm['best_m'])}; subject SD {fmt(mm['subject_sd'])}, residual SD "
                      f"{fmt(mm['residual_sd'])} (log s); {mm['n_trials']} trials; "
                      + ("the fit converged." if mm["converged"] else "the fit did NOT converge: its numbers are the "
                         "optimiser's last step, not an estimate; the answer above does not use them.")
                      + (" The subject SD is at its lower bound 0: the model finds no variation between "
                         "subjects beyond "
                         "the trials' own, which with few subjects says little." if mm["subject_sd"] < 1e-6 else ""))
    else:
        lines[-1] += mm["note"] + "."
    if r.get("method") == "subject curves":
        lines += ["", "Degree sensitivity: does the best m depend on the degree? The subjects' own curves of degree "
                      "2-4 (no AIC: there is no one table of level means to fit):", "",
                  "| degree | best m |", "|---|---|"]
        lines += [f"| {c['degree']} | {fmt(c['best_m'])} |" for c in r["model_comparison"]]
        return lines
    lines += ["", "Degree sensitivity: is a quartic justified, and does the best m depend on it? Polynomials of degree "
                  "2-4 on the level means:", "",
              "| degree | AIC | BIC | R² | leave-one-level-out RMSE s | best m |", "|---|---|---|---|---|---|"]
    for c in r["model_comparison"]:
        aic, bic = ("saturated, not ranked",) * 2 if c["saturated"] else (fmt(c["aic"], 2), fmt(c["bic"], 2))
        lines.append(f"| {c['degree']} | {aic} | {bic} | {fmt(c['r2'])} | {fmt(c['loo_rmse_s'])} | "
                     f"{fmt(c['best_m'])} |")
    lines += ["", f"Lowest AIC among the fits that leave residual degrees of freedom: "
                  f"{'degree ' + str(r['best_degree_by_aic']) if r['best_degree_by_aic'] else 'none'}."]
    return lines


def _cell(cleaning: dict) -> str:
    width = cleaning.get("cell_width")
    return "subject x level cell" if width is None else f"subject x m rounded to a multiple of {width:g}"


def _data(r: dict) -> list[str]:
    """What the cleaning dropped, the data quality per session, and what was skipped."""
    lines = []
    cl = r["cleaning"]
    lines += ["", "## Data", "",
              f"Practice trials dropped: {cl['counts']['practice']}. Main trials: {cl['main_trials']}; without an RT "
              f"(timed out): {cl['counts']['no_rt']}; outliers: {cl['counts']['outliers']} (RT outside "
              f"[{cl['rt_min']}, {cl['rt_max']}] s, then rule '{cl['rule']}' with k = {cl['k']}: log RT residuals "
              f"from the other trials of each {_cell(cl)} against the subject's spread). "
              f"RT trials: {cl['rt_trials']}, of which correct: {cl['correct_rt_trials']} "
              f"({cl['fitted_correct_rt_trials']} "
              "on the fitted levels). Outliers per subject: " + ", ".join(
                  f"{k} {v}" for k, v in cl["counts"].get("outliers_by_subject", {}).items()) + ".", ""]
    lines += [""] + quality_markdown(r.get("session_quality", []))
    for s in r["input"]["skipped"]:
        lines.append(f"- skipped `{s['file']}`: {s['reason']}")
    for n in r["input"]["notes"]:
        lines.append(f"- {n}")
    if r["input"]["excluded"]:
        lines.append(f"- excluded: {', '.join(r['input']['excluded'])}")
    return lines


def _derivative_description(result: AnalysisResult, out: Path) -> Path:
    """The report folder is a BIDS derivative dataset of the results folder it analyses."""
    sw = software()
    source = Path(result.input.folder).resolve()
    path = out / "dataset_description.json"
    write_json(path, {
        "Name": f"analysis of {source.name}", "BIDSVersion": BIDS_VERSION, "DatasetType": "derivative",
        "GeneratedBy": [{"Name": f"{sw['Name']} analyze", "Version": sw["Version"],
                         "Description": f"code SHA-256 {sw['CodeSHA256']}"}],
        "SourceDatasets": [{"URL": source.as_uri()}]})
    return path


REPORT_FILES = ("dataset_description.json", "report.json", "report.md", "summary.csv", "fig7_rt_by_level.png",
                "fig7_rt_by_level.pdf", "accuracy_by_level.png", "accuracy_by_level.pdf")


class ReportFolderError(CommandError, ValueError):
    """The report folder holds files analyze did not write (it is replaced whole)."""


def check_report_folder(out: Path) -> None:
    """ReportFolderError if `out` holds files analyze does not write: the report folder is replaced whole."""
    foreign = sorted(p.name for p in Path(out).iterdir() if p.name not in REPORT_FILES) if Path(out).is_dir() else []
    if foreign:
        raise ReportFolderError(f"{out} holds files analyze did not write ({', '.join(foreign[:5])}); the report "
                                "folder is replaced whole: pass another --out")


def write_report(result: AnalysisResult, out: Path, formats=FORMATS) -> list[Path]:
    """Write the chosen report files as the folder `out`, whole: into a temporary folder beside it,
    which then replaces it (core.atomic.new_folder), so a reader, or a rerun after a kill
    or a full disk, finds the old report whole or the new one whole, never a new report.md beside old
    figures. Returns the final paths. ReportFolderError if `out` holds files analyze does not write."""
    out = Path(out)
    check_report_folder(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with new_folder(out) as tmp:  # a killed run's half-written report is cleared first
        names = _write_files(result, tmp, formats)
    return [out / n for n in names]


def _write_files(result: AnalysisResult, folder: Path, formats) -> list[str]:
    r = result.as_dict()
    written = [_derivative_description(result, folder).name]
    if "json" in formats:
        (folder / "report.json").write_text(json.dumps(r, indent=1, default=float))
        written.append("report.json")
    if "md" in formats:
        (folder / "report.md").write_text(markdown(result))
        written.append("report.md")
    if "csv" in formats:
        pd.DataFrame(r["summary_table"]).to_csv(folder / "summary.csv", index=False)
        written.append("summary.csv")
    figure_formats = [f for f in ("png", "pdf") if f in formats]
    if figure_formats:
        from .plots import plot_accuracy, plot_rt
        for f in figure_formats:
            written += [plot_rt(r, folder / f"fig7_rt_by_level.{f}").name,
                        plot_accuracy(r, folder / f"accuracy_by_level.{f}").name]
    return written
