"""Tables from a results dict: printed to the terminal and written as Markdown + JSON.

Times are medians in ns per evaluation; ratios are armgen ÷ reference, so a
ratio below 1 means armgen is faster.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

Table = tuple[str, list[str], list[list[str]]]


def throughput_table(res: dict[str, Any]) -> Table:
    from .functions import throughput_table as table  # bench.functions imports this module's cell helpers

    return table(res)


def ns(x: float | None) -> str:
    """A time [ns] for a table cell."""
    if x is None or not math.isfinite(x):
        return "–"
    if x >= 1000:
        return f"{x:,.0f}"
    if x >= 100:
        return f"{x:.0f}"
    return f"{x:.1f}"


def ratio(a: float | None, b: float | None) -> str:
    """``a / b`` as a table cell ("0.85×")."""
    if a is None or b is None or not b:
        return "–"
    return f"{a / b:.2f}×"


def dev(x: float | None) -> str:
    """A deviation for a table cell."""
    return "–" if x is None else f"{x:.1e}"


def _med(entry: dict[str, Any] | None) -> float | None:
    return None if entry is None else entry.get("median_ns")


def _target(ok: bool | None) -> str:
    return "–" if ok is None else ("met" if ok else "MISSED")


def tables(res: dict[str, Any]) -> list[Table]:
    """All tables of one results dict (one group of functions)."""
    funcs = res["functions"]
    n_batch = res["settings"]["n_batch"]
    out: list[Table] = []

    rows = []
    for name, f in funcs.items():
        c = f["c"]
        a, cas, pc = _med(c["armgen"]), _med(c["casadi"]), _med(c.get("pinocchio_cpp"))
        rows.append([name, ns(a), ns(cas), ratio(a, cas), ns(pc), ratio(a, pc), _target(f["targets"]["c_vs_casadi"])])
    out.append(("C, single call, no Python (median ns per call; all at MATH_FLAGS)",
                ["function", "armgen C", "CasADi SX C", "armgen/CasADi", "Pinocchio C++", "armgen/Pinocchio",
                 "target armgen ≤ CasADi"], rows))
    if res.get("others"):
        rows = [[name, "(" + ", ".join(o["inputs"]) + ")", " + ".join(map(str, o["out_sizes"])), f"{o['ops']:,}",
                 ns(_med(o["c"])), ns(_med(o["python"]))] for name, o in res["others"].items()]
        out.append(("The other generated functions, armgen alone (no counterpart in the comparison set; median ns "
                    "per call, C at MATH_FLAGS, the same cycled inputs)",
                    ["function", "inputs", "outputs (doubles)", "ops", "armgen C", "armgen from Python"], rows))

    rows = []
    for name, f in funcs.items():
        c, p = f["c"], f["python"]
        single, batch, pyb = _med(c["armgen"]), _med(c["batch"]), _med(p["batch"])
        loop, loop1 = _med(c["loop"]), _med(c.get("loop_one_output"))
        rows.append([name, ns(single), ns(batch), ratio(batch, single), ns(loop), ns(loop1), ratio(batch, loop1),
                     ns(pyb), ratio(pyb, batch), _target(f["targets"]["batch_vs_single"])])
    out.append((f"Batch, N = {n_batch:,} configurations (ns per evaluation)",
                ["function", "C single", "C batch", "batch/single", "single calls over the N inputs",
                 "same, one output buffer", "batch/that", "Python batch", "Python/C batch",
                 "target batch ≤ 1.5× single"],
                rows))

    out.append(throughput_table(res))

    rows = []
    for name, f in funcs.items():
        p = f["python"]
        a, pin, cas, cb = _med(p["armgen"]), _med(p["pinocchio"]), _med(p["casadi_buffer"]), _med(p["casadi_backend"])
        rows.append([name, ns(a), ns(pin), ratio(a, pin), ns(cas), ratio(a, cas), ns(cb),
                     _target(f["targets"]["python_vs_pinocchio"])])
    floor = res.get("python_floor")
    out.append((f"Python, single call (median ns per call, loop included; a bare `id(q)` loop costs "
                f"{ns(_med(floor))} ns)",
                ["function", "armgen robot.f(q)", "Pinocchio Python", "armgen/Pinocchio", "CasADi Function.buffer()",
                 "armgen/CasADi", "armgen CasADi backend", "target armgen ≤ Pinocchio"], rows))

    names = list(funcs)
    header = ["flags"]
    for name in names:
        header += [f"{name} [ns]", "vs -O2"]
    header += ["max dev from -O2 (relative)", *(f"CasADi {name} [ns]" for name in names), "libm calls (armgen)"]
    rows = []
    base_key = res["flag_sets"][0]["key"]
    for fs in res["flag_sets"]:
        key = fs["key"]
        label = f"**{fs['label']}** (MATH_FLAGS)" if fs["is_math_flags"] else fs["label"]
        row = [label]
        worst = 0.0
        for name in names:
            fl = funcs[name]["flags"]
            row += [ns(_med(fl[key]["armgen"])), ratio(_med(fl[key]["armgen"]), _med(fl[base_key]["armgen"]))]
            worst = max(worst, fl[key]["armgen"]["max_dev_vs_first"])
        row.append(dev(worst))
        row += [ns(_med(funcs[name]["flags"][key]["casadi"])) for name in names]
        row.append(", ".join(fs["libm_calls"]["armgen"]) or "none")
        rows.append(row)
    out.append((f"Compiler flags for the generated {res['robot']}.c (median ns per call; every set also has "
                f"{' '.join(res['settings']['common_flags'])})", header, rows))

    rows = []
    for name, f in funcs.items():
        x, c = f["inline_trig_experiment"], f["c"]
        a, xa = _med(c["armgen"]), _med(x["single"])
        an, xn = _med(c.get("loop_one_output")), _med(x["loop_one_output"])
        ab, xb = _med(c["batch"]), _med(x["batch"])
        rows.append([name, ns(a), ns(xa), ratio(xa, a), ns(an), ns(xn), ratio(xn, an), ns(ab), ns(xb), ratio(xb, ab),
                     dev(x["max_dev_vs_libm"])])
    out.append(("Experiment, not shipped code: the generated C with sin/cos inlined branch-free (bench/c/fast_trig.h) "
                "instead of libm calls (median ns per evaluation)",
                ["function", "armgen C", "inline trig", "ratio", "over N inputs", "inline trig", "ratio", "batch",
                 "inline trig", "ratio", "max dev from libm build"], rows))

    rows = []
    for name, f in funcs.items():
        ag = f["agreement"]
        rows.append([name, dev(ag.get("armgen_c_vs_casadi_c")), dev(ag.get("armgen_python_vs_c")),
                     dev(ag.get("casadi_python")), dev(ag.get("pinocchio_python")), dev(ag.get("pinocchio_cpp")),
                     dev(ag["tolerance"]) + (" × cond(M)" if ag.get("scaled_by_condition") else ""),
                     "ok" if ag["ok"] else "FAILED"])
    out.append((f"Agreement: max over {res['settings']['dump']} configurations of |armgen − reference|∞ / "
                "max(1, |armgen|∞) (and ÷ cond(M(q)) where the tolerance says so)",
                ["function", "C vs CasADi C", "Python vs C harness", "CasADi (Python)", "Pinocchio Python",
                 "Pinocchio C++", "tolerance", "result"], rows))
    return out


def markdown_table(title: str, header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = [f"### {title}", "", "| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def notes(res: dict[str, Any]) -> list[str]:
    """Free-text lines under the tables (floors, skipped functions, what was not run)."""
    lines = []
    floor = res.get("libm_sincos")
    if floor:
        lines.append(f"- libm floor: {res['dof']} × sin + cos (merged to sincos by gcc) alone cost "
                     f"{ns(_med(floor))} ns per configuration at MATH_FLAGS cycling over "
                     f"{res['settings']['cycle']} configurations, {ns(_med(res.get('libm_sincos_n_inputs')))} ns "
                     f"over the {res['settings']['n_batch']:,} batch inputs (libm's range branches are "
                     "predictable in a short cycle, not over random inputs).")
    for s in res.get("skipped", []):
        lines.append(f"- skipped {s}")
    for s in res.get("not_run", []):
        lines.append(f"- not run: {s}")
    return lines


def render_markdown(res: dict[str, Any]) -> str:
    sysinfo = res["system"]
    head = [
        f"# armgen benchmark: {res['group']} ({res['robot']})",
        "",
        "Generated by `make bench` (`python -m bench`); see bench/README.md for what each column means.",
        "",
        f"- date: {sysinfo['date']}, armgen commit {sysinfo['git_commit']}",
        f"- CPU: {sysinfo['cpu']} ({sysinfo['logical_cpus']} logical CPUs; {', '.join(sysinfo['cpu_features'])}); "
        f"load average at start {', '.join(f'{x:.2f}' for x in sysinfo['load_average_at_start'] or [])}",
        f"- compiler: {sysinfo['cc_version']}; MATH_FLAGS `{' '.join(sysinfo['math_flags'])}`, "
        f"GLUE_FLAGS `{' '.join(sysinfo['glue_flags'])}`",
        f"- Python {sysinfo['python']}; " + ", ".join(f"{k} {v}" for k, v in sysinfo["versions"].items()),
        f"- settings: {res['settings']['c_samples']} interleaved C samples of ~{res['settings']['sample_ms']} ms, "
        f"{res['settings']['python_rounds']} interleaved Python rounds; single calls cycle over "
        f"{res['settings']['cycle']} configurations; batch N = {res['settings']['n_batch']:,}",
        "",
    ]
    body = [markdown_table(*t) for t in tables(res)]
    return "\n".join(head) + "\n" + "\n".join(body) + "\n" + "\n".join(notes(res)) + "\n"


def print_text_table(title: str, header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    """One table as aligned plain-text columns on stdout."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    print(f"\n{title}")
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))


def write_results(folder: Path, stem: str, markdown: str, res: dict[str, Any]) -> tuple[Path, Path]:
    """Write ``<stem>.md`` and ``<stem>.json`` atomically (through ``.tmp`` files)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for suffix, text in ((".md", markdown), (".json", json.dumps(res, indent=1) + "\n")):
        path = folder / f"{stem}{suffix}"
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(text)
        tmp.replace(path)
        paths.append(path)
    return paths[0], paths[1]


def print_tables(res: dict[str, Any]) -> None:
    for table in tables(res):
        print_text_table(*table)
    for line in notes(res):
        print(line)


def write(res: dict[str, Any], folder: Path) -> tuple[Path, Path]:
    """Write ``<group>.md`` and ``<group>.json``."""
    return write_results(folder, res["group"], render_markdown(res), res)
