"""The tables of docs/scenarios.md from scenarios_study's rows:
`python3 scripts/scenarios_tables.py STUDY.tsv SECONDS CORES OUTDIR` writes OUTDIR/scenarios.md
(the goals per case, R_t and method, then every fold of the scenarios) and OUTDIR/times.md."""
import csv
import os
import sys

study, secs, cores, out = sys.argv[1:5]
rows = list(csv.DictReader(open(study), delimiter="\t"))
# The joint placement each method makes by default (lpnn bake --scenarios), or with
# SCENARIO_FOLD=balanced its balanced fold (--scenario-cost balanced).
DEFAULT = {
    "lpnn+polish": "joint (cost mean, pools joined)",
    "greedy": "joint (cost mean)",
}
if os.environ.get("SCENARIO_FOLD") == "balanced":
    DEFAULT = {
        "lpnn+polish": "joint (cost balanced, pools joined)",
        "greedy": "joint (cost balanced)",
    }
place = [r for r in rows if r["kind"] == "place"]
times = [r for r in rows if r["kind"] == "time"]


def f(x):
    return float(x)


def names(case):
    """The case's two scenario names, from its 'for X alone' rows."""
    seen = []
    for r in place:
        if r["case"] == case and r["variant"].startswith("for "):
            n = r["variant"][4:-6]
            if n not in seen:
                seen.append(n)
    return seen


lines = [
    f"`scripts/scenarios_study.sh` ({secs} s on {cores} cores). Display error, percent, at the same",
    "1024 evaluation points in both scenarios (A, then B). *joint*: one layout placed for both, as",
    "`lpnn bake --scenarios` places it; *alone*: the same method's layout placed for that scenario",
    "only, at the same count. *vs alone*: joint / alone in that scenario (goal at most 1.05x).",
    "*vs the other's*: in the joint layout's worse scenario, its error against the layout placed",
    "for the other scenario alone (goal at least 10% lower where the scenarios differ).",
    "",
    "| case | R_t | method | probes | A | B | A: joint / alone | B: joint / alone | vs alone A, B | worse scenario: joint / the other's | lower by |",
    "| --- | ---: | --- | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: |",
]
summary = [
    "Measured by `scripts/scenarios_study.sh` (lpnn+polish, the default; greedy and every fold in",
    "[`docs/scenarios.md`](docs/scenarios.md)): display error %, one layout placed for both",
    "scenarios (*joint*) against the same method's layout placed for each scenario alone, at the",
    "same count and the same 1024 evaluation points.",
    "",
    "| case | R_t | probes | A / B | A: joint / alone | B: joint / alone | worse scenario: joint / placed for the other |",
    "| --- | ---: | ---: | --- | ---: | ---: | ---: |",
]
goal_rows = 0
met_alone = 0
met_other = 0
for r in place:
    if r["variant"] != DEFAULT.get(r["method"]):
        continue
    case, rt, m = r["case"], r["rt"], r["method"]
    if len(names(case)) < 2:
        continue
    a, b = names(case)
    alone = {
        n: next(
            x
            for x in place
            if x["case"] == case and x["rt"] == rt and x["method"] == m and x["variant"] == f"for {n} alone"
        )
        for n in (a, b)
        if any(x["case"] == case and x["rt"] == rt and x["method"] == m and x["variant"] == f"for {n} alone" for x in place)
    }
    if len(alone) < 2:
        continue
    ja, jb = f(r["display_a"]), f(r["display_b"])
    aa, bb = f(alone[a]["display_a"]), f(alone[b]["display_b"])
    ra, rb = ja / aa, jb / bb
    # The joint layout's worse scenario, and the layout placed for the other one there.
    if ja >= jb:
        worse, joint_w, other = a, ja, f(alone[b]["display_a"])
    else:
        worse, joint_w, other = b, jb, f(alone[a]["display_b"])
    lower = 1.0 - joint_w / other
    goal_rows += 1
    met_alone += ra <= 1.05 and rb <= 1.05
    met_other += lower >= 0.10
    if m == "lpnn+polish":
        summary.append(
            f"| {case} | {rt} | {r['probes']} | {a} / {b} | {ja:.2f} / {aa:.2f} ({ra:.2f}x) | {jb:.2f} / {bb:.2f} ({rb:.2f}x) | "
            f"{worse}: {joint_w:.2f} / {other:.2f} ({100 * lower:.0f}% lower) |"
        )
    lines.append(
        f"| {case} | {rt} | {m} | {r['probes']} | {a} | {b} | {ja:.2f} / {aa:.2f} | {jb:.2f} / {bb:.2f} | "
        f"{ra:.3f}x, {rb:.3f}x | {worse}: {joint_w:.2f} / {other:.2f} | {100 * lower:.0f}% |"
    )
lines += [
    "",
    f"Within 1.05x of alone in both scenarios: {met_alone} of {goal_rows} rows; at least 10% below the",
    f"other scenario's layout in the worse scenario: {met_other} of {goal_rows}.",
    "",
    "Every fold, joint layouts (noise floor: the reference bake's own error against a second bake):",
    "",
    "| case | R_t | method | variant | probes | display A | display B | worst | relative RMSE A, B | noise floor A, B | placement s |",
    "| --- | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
]
for r in place:
    if not r["variant"].startswith("joint"):
        continue
    da, db = f(r["display_a"]), f(r["display_b"])
    lines.append(
        f"| {r['case']} | {r['rt']} | {r['method']} | {r['variant']} | {r['probes']} | {da:.2f} | {db:.2f} | "
        f"{max(da, db):.2f} | {f(r['rmse_a']):.3f}, {f(r['rmse_b']):.3f} | {f(r['noise_a']):.2f}, {f(r['noise_b']):.2f} | {r['seconds']} |"
    )
open(f"{out}/scenarios.md", "w").write("\n".join(lines) + "\n")
open(f"{out}/summary.md", "w").write("\n".join(summary) + "\n")

t = [
    "The bake of both scenarios against each alone, the faster of two runs each (classification,",
    "radiance, features, both sets of evaluation points; one process, nothing beside it).",
    "*shared*: a bake alone less its scenario's own bakes (its radiance and its two reference",
    "bakes), the least over the scenarios; *bound*: shared once plus every scenario's own bakes.",
    "Goal: both at most 1.10x the bound.",
    "",
    "| case | triangles | free candidates | A alone s | B alone s | shared s | bound s | both s | both / bound |",
    "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
]
for r in times:
    t.append(
        f"| {r['case']} | {int(r['triangles']):,} | {int(r['free']):,} | {f(r['display_a']):.2f} | {f(r['noise_a']):.2f} | "
        f"{f(r['noise_b']):.2f} | {f(r['rmse_a']):.2f} | {f(r['display_b']):.2f} | {f(r['rmse_b']):.3f}x |"
    )
open(f"{out}/times.md", "w").write("\n".join(t) + "\n")
