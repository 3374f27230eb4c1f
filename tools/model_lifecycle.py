#!/usr/bin/env python3
"""The model's life on the car, end to end in simulation (issue 30; docs/model-lifecycle.md):
record ROS races against an opponent no shipped model was trained on, extract the bags, fine-tune
the shipped KM-DKL model on them, gate it against the shipped model on held-out logs of that
opponent and of the trained ones, then swap it into a running race.

    source env.sh && python tools/model_lifecycle.py [--out out/lifecycle] [--results results/lifecycle]

Steps (each one a command a team runs on its own bags; a step whose output exists is not run again,
--fresh starts over):

1. record: `roslaunch kmdkl_racing sim_race.launch policy:=cooperative profile:=realistic record:=true
   ...`, races of `--laps` laps (2) on successive seeds until the EV has completed `--train-laps`
   (10) for fine-tuning, then `--heldout-laps` (8) more held out (a race that ends in a major
   collision gives fewer laps), EV on the shipped KM-DKL model, nodes at normal priority
   (realtime:=false) at `--real-time-factor` (default 0.5);
2. extract: `kmdkl-racing extract-bag BAGS --out DIR --policy cooperative` (the EV's own state and the
   opponent's as the EV received it, as on a car);
3. generate: the bulk of the held-out logs headless (`kmdkl-racing generate`, realistic profile):
   `--heldout-races` races (default 8) per policy (cooperative, aggressive, passive) on seeds no
   training set uses, and the rehearsal data: the shipped models' own training data, regenerated
   from config/datasets.yaml's presets (36 races per trained policy; `--rehearsal-races` fewer);
4. finetune: `kmdkl-racing finetune --from config/models/kmdkl --data <recorded> --rehearse <rehearsal>
   --rehearsal-ratio 20` (timed: the wall time of the whole command);
5. gate: `kmdkl-racing gate --baseline config/models/kmdkl --candidate <fine-tuned> --logs <ROS held-out
   cooperative> <generated cooperative> <aggressive> <passive>`;
6. swap: a ROS race against the cooperative OV on the shipped model, with tools/swap_client.py setting
   predictor_node's model_dir to the fine-tuned model after 8 s of simulated time (only when the gate
   passed, unless --swap-anyway): latency, gaps between prediction stamps, stand-ins.

Writes under --results: summary.json (every figure, the commands, the machine's load), summary.md,
gate.json, gate.txt (the gate's table), model_card.txt (model-info of the fine-tuned model),
swap.json, gate.png. Takes about 35 min on an idle 2-core machine.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]
SHIPPED = REPOSITORY / "config" / "models" / "kmdkl"
NEW_POLICY = "cooperative"
TRAINED_POLICIES = ("aggressive", "passive")
# seeds no shipped dataset (config/datasets.yaml: 100000+, 200000+, 300000+) nor the experiment uses
SEEDS = {"ros_train": 950000, "ros_heldout": 960000, "swap": 970000,
         "heldout_cooperative": 915000, "heldout_aggressive": 925000, "heldout_passive": 935000}


def log(text: str) -> None:
    print("[lifecycle %s] %s" % (time.strftime("%H:%M:%S"), text), flush=True)


def run(command, env=None, timeout=None, output=None) -> dict:
    """Run a command (printed), its output to `output` (a file) or through; returns rc and seconds."""
    log("$ " + " ".join(str(part) for part in command))
    started = time.monotonic()
    if output is None:
        code = subprocess.run([str(part) for part in command], env=env, timeout=timeout).returncode
    else:
        with open(output, "w") as handle:
            code = subprocess.run([str(part) for part in command], env=env, timeout=timeout, stdout=handle,
                                  stderr=subprocess.STDOUT).returncode
    return {"rc": code, "seconds": round(time.monotonic() - started, 1),
            "command": " ".join(str(part) for part in command)}


def ros_race(out: Path, name: str, seed: int, laps: int, rtf: float, bag: bool = True):
    """One recorded ROS race; returns the bag's path (None when the race did not finish) and the run."""
    race_dir = out / "races" / name
    race_dir.mkdir(parents=True, exist_ok=True)
    bag_path = out / "bags" / name
    bag_path.parent.mkdir(parents=True, exist_ok=True)
    command = ["roslaunch", "kmdkl_racing", "sim_race.launch", "predictor:=kmdkl", "policy:=%s" % NEW_POLICY,
               "profile:=realistic", "seed:=%d" % seed, "laps:=%d" % laps, "out:=%s" % race_dir,
               "real_time_factor:=%g" % rtf, "realtime:=false", "max_wall_time:=%g" % (0.04 / rtf)]
    if bag:
        command += ["record:=true", "bag:=%s" % bag_path]
    env = dict(os.environ, ROS_HOME=str(race_dir / "ros"))
    result = run(command, env=env, timeout=900, output=race_dir / "roslaunch.log")
    finished = (race_dir / "result.json").is_file()
    path = Path(str(bag_path) + ".bag")
    return (path if finished and path.is_file() else None), dict(result, finished=finished)


def _laps(race_dir: Path) -> int:
    try:
        return int(json.loads((race_dir / "result.json").read_text()).get("laps_completed") or 0)
    except (OSError, ValueError):
        return 0


def step_record(args, out: Path, summary: dict) -> dict:
    """Race (and record) until each part has its laps: a race that ends early (a major collision)
    gives fewer, and the next seed races on."""
    bags = {"train": [], "heldout": []}
    runs, laps = [], {}
    for part, wanted in (("train", args.train_laps), ("heldout", args.heldout_laps)):
        laps[part] = 0
        for index in range(3 * max(1, -(-wanted // args.laps))):
            if laps[part] >= wanted:
                break
            name = "%s_%s_%02d" % (NEW_POLICY, part, index)
            race_dir = out / "races" / name
            existing = out / "bags" / (name + ".bag")
            if existing.is_file() and (race_dir / "result.json").is_file():
                path = existing
            else:
                path, result = ros_race(out, name, SEEDS["ros_" + part] + index, args.laps, args.real_time_factor)
                runs.append(dict(result, name=name, laps=_laps(race_dir)))
            if path is None:
                log("race %s did not finish (see %s): left out" % (name, race_dir / "roslaunch.log"))
                continue
            bags[part].append(path)
            laps[part] += _laps(race_dir)
    if laps["train"] < args.train_laps or not bags["heldout"]:
        raise SystemExit("the ROS races gave %d laps for training (%d wanted) and %d held-out bag(s): see %s/races"
                         % (laps["train"], args.train_laps, len(bags["heldout"]), out))
    runs = runs or summary.get("record", {}).get("runs", [])  # a resumed loop keeps the first run's figures
    summary["record"] = {"bags": {part: [p.name for p in paths] for part, paths in bags.items()}, "runs": runs,
                         "laps": laps, "laps_per_race": args.laps, "real_time_factor": args.real_time_factor,
                         "policy": NEW_POLICY, "profile": "realistic"}
    return bags


def step_extract(bags: dict, out: Path, summary: dict) -> dict:
    datasets = {}
    for part, paths in bags.items():
        directory = out / "datasets" / ("%s_ros_%s" % (NEW_POLICY, part))
        if not (directory / "dataset.json").is_file():
            result = run(["kmdkl-racing", "extract-bag"] + list(paths) + ["--out", directory, "--policy", NEW_POLICY],
                         output=out / ("extract_%s.log" % part))
            if result["rc"] != 0:
                raise SystemExit("extract-bag failed: %s" % (out / ("extract_%s.log" % part)))
        datasets[part] = directory
    summary["extract"] = {part: _dataset_figures(directory) for part, directory in datasets.items()}
    return datasets


def _dataset_figures(directory: Path) -> dict:
    metadata = json.loads((directory / "dataset.json").read_text())
    races = metadata.get("races", [])
    seconds = sum(race.get("samples", 0) for race in races) * float(metadata["dt"])
    return {"directory": directory.name, "races": len(races), "seconds": round(seconds, 1),
            "policy": metadata.get("policy")}


def step_generate(args, out: Path, summary: dict) -> dict:
    sys.path.insert(0, str(REPOSITORY / "src"))
    from kmdkl_racing.apps.generate import dataset_presets

    presets = dataset_presets()
    plan = [("heldout_%s" % policy, policy, args.heldout_races, SEEDS["heldout_%s" % policy])
            for policy in (NEW_POLICY,) + TRAINED_POLICIES]
    plan += [("rehearse_%s" % policy, policy, args.rehearsal_races or presets[policy].races, presets[policy].seed)
             for policy in TRAINED_POLICIES]
    datasets, runs = {}, []
    for name, policy, races, seed in plan:
        directory = out / "datasets" / name
        if not (directory / "dataset.json").is_file():
            result = run(["kmdkl-racing", "generate", "--policy", policy, "--races", races, "--laps", args.laps,
                          "--seed", seed, "--out", directory, "--no-progress"], output=out / ("%s.log" % name))
            runs.append(dict(result, name=name))
            if result["rc"] != 0:
                raise SystemExit("generate failed: %s" % (out / ("%s.log" % name)))
        datasets[name] = directory
    previous = {run["name"]: run for run in summary.get("generate", {}).get("runs", [])}
    previous.update((run["name"], run) for run in runs)
    summary["generate"] = {"runs": [previous[name] for name, *_ in plan if name in previous],
                           "datasets": {name: dict(_dataset_figures(d), seed_first=seed)
                                        for (name, _, _, seed), d in zip(plan, datasets.values())}}
    return datasets


def step_finetune(args, out: Path, train: Path, generated: dict, summary: dict) -> Path:
    model = out / "models" / ("kmdkl_%s" % NEW_POLICY)
    if not (model / "model.json").is_file():
        command = ["kmdkl-racing", "finetune", "--from", SHIPPED, "--data", train, "--out", model,
                   "--rehearse"] + [generated["rehearse_%s" % p] for p in TRAINED_POLICIES] + [
                   "--rehearsal-ratio", args.rehearsal_ratio, "--no-progress"]
        load = os.getloadavg()
        result = run(command, output=out / "finetune.log")
        if result["rc"] != 0:
            raise SystemExit("finetune failed: %s" % (out / "finetune.log"))
        summary["finetune"] = dict(result, load_average_before=load, load_average_after=os.getloadavg())
    card = json.loads((model / "model.json").read_text())
    summary.setdefault("finetune", {}).update(
        model_id=card["id"], parent=card["parent"]["id"], total_seconds=card["training"]["total_seconds"],
        epochs_run=card["training"]["epochs_run"], best_epoch=card["training"]["best_epoch"],
        stopped_by=card["training"]["stopped_by"], windows=card["data"]["windows"],
        rehearsal_windows=(card["data"].get("rehearsal") or {}).get("windows"),
        start_validation_nll=card["training"].get("start_validation_nll"),
        best_validation_nll=card["training"]["best_validation_nll"], log_tail=_tail(out / "finetune.log", 6))
    return model


def _tail(path: Path, lines: int) -> list:
    return path.read_text(errors="replace").splitlines()[-lines:] if path.is_file() else []


def step_gate(out: Path, model: Path, datasets: dict, generated: dict, summary: dict) -> dict:
    logs = [datasets["heldout"], generated["heldout_%s" % NEW_POLICY]] + [generated["heldout_%s" % p]
                                                                          for p in TRAINED_POLICIES]
    gate_json = out / "gate.json"
    if not gate_json.is_file():
        result = run(["kmdkl-racing", "gate", "--baseline", SHIPPED, "--candidate", model, "--logs"] + logs
                     + ["--out", gate_json], output=out / "gate.txt")
        summary["gate_run"] = result
        if result["rc"] not in (0, 1):
            raise SystemExit("gate failed to run: %s" % (out / "gate.txt"))
    document = json.loads(gate_json.read_text())
    summary["gate"] = {"verdict": document["verdict"], "failures": document["failures"], "groups": {
        group["name"]: {"predictions": group["predictions"], "blocks": group["blocks"],
                        "metrics": {name: {key: row.get(key) for key in ("baseline", "candidate", "difference", "low",
                                                                         "high", "relative_change", "relative_low",
                                                                         "relative_high", "p", "worse", "better")}
                                    for name, row in group["metrics"].items()}}
        for group in document["groups"]}}
    return document


def step_swap(args, out: Path, model: Path, summary: dict) -> None:
    swap_json = out / "swap.json"
    if swap_json.is_file():
        summary["swap"] = {k: v for k, v in json.loads(swap_json.read_text()).items() if k != "messages"}
        return
    race_dir = out / "races" / "swap"
    race_dir.mkdir(parents=True, exist_ok=True)
    rtf = args.real_time_factor
    command = ["roslaunch", "kmdkl_racing", "sim_race.launch", "predictor:=kmdkl", "policy:=%s" % NEW_POLICY,
               "profile:=realistic", "seed:=%d" % SEEDS["swap"], "laps:=%d" % (args.laps + 2),
               "out:=%s" % race_dir, "real_time_factor:=%g" % rtf, "realtime:=false",
               "max_wall_time:=%g" % (0.04 / rtf), "record:=true", "bag:=%s" % (out / "bags" / "swap")]
    env = dict(os.environ, ROS_HOME=str(race_dir / "ros"))
    log("$ " + " ".join(command))
    with open(race_dir / "roslaunch.log", "w") as handle:
        race = subprocess.Popen(command, env=env, stdout=handle, stderr=subprocess.STDOUT)
        try:
            client = run([sys.executable, REPOSITORY / "tools" / "swap_client.py", "--model-dir", model.resolve(),
                          "--out", swap_json], env=env, timeout=900)
            race.wait(timeout=900)
        finally:
            if race.poll() is None:
                race.terminate()
                race.wait(timeout=60)
    if client["rc"] != 0 or not swap_json.is_file():
        raise SystemExit("the swap race failed: see %s" % race_dir)
    summary["swap"] = {k: v for k, v in json.loads(swap_json.read_text()).items() if k != "messages"}
    summary["swap"]["race_finished"] = (race_dir / "result.json").is_file()


def write_results(out: Path, results: Path, summary: dict) -> None:
    results.mkdir(parents=True, exist_ok=True)
    for name in ("gate.json", "gate.txt", "swap.json"):
        if (out / name).is_file():
            shutil.copyfile(out / name, results / name)
    model = out / "models" / ("kmdkl_%s" % NEW_POLICY)
    info = subprocess.run(["kmdkl-racing", "model-info", str(model)], stdout=subprocess.PIPE, text=True)
    (results / "model_card.txt").write_text(info.stdout)
    card = json.loads((model / "model.json").read_text())
    (results / "model_card.json").write_text(json.dumps({k: v for k, v in card.items()
                                                         if k not in ("normalization", "probe")}, indent=1) + "\n")
    (results / "summary.json").write_text(json.dumps(summary, indent=1, default=str) + "\n")
    (results / "summary.md").write_text("\n".join(summary_lines(summary)) + "\n")
    plot_gate(summary, results / "gate.png")


def summary_lines(summary: dict) -> list:
    lines = ["# The model lifecycle loop in simulation (tools/model_lifecycle.py)", "",
             "Commit %s, %s; load average at the start %s on %d CPUs." % (
                 summary.get("commit"), summary.get("started"),
                 "/".join("%.1f" % v for v in summary.get("load_average_start", [])), os.cpu_count())]
    record = summary.get("record", {})
    extract = summary.get("extract", {})
    if extract:
        laps = record.get("laps", {})
        lines += ["", "Recorded ROS races (record.launch) against the %s OV: %s for fine-tuning (%s EV laps, %s s "
                  "extracted), %s held out (%s laps, %s s)." % (
                      NEW_POLICY, len(record.get("bags", {}).get("train", [])), laps.get("train"),
                      extract["train"]["seconds"], len(record.get("bags", {}).get("heldout", [])),
                      laps.get("heldout"), extract["heldout"]["seconds"])]
    finetune = summary.get("finetune", {})
    if finetune:
        lines += ["", "Fine-tune of %s: %s (wall time of the command %s s, %s s by its card; best epoch %s of %s, "
                  "stopped by %s; validation NLL %s from the parent's %s)." % (
                      finetune.get("parent"), finetune.get("model_id"), finetune.get("seconds"),
                      finetune.get("total_seconds"), finetune.get("best_epoch"), finetune.get("epochs_run"),
                      finetune.get("stopped_by"), finetune.get("best_validation_nll"),
                      finetune.get("start_validation_nll"))]
    gate = summary.get("gate")
    if gate:
        lines += ["", "Gate: **%s**." % gate["verdict"].upper(), "",
                  "| logs | predictions | lon+lat MSE shipped | fine-tuned | change [95 %] | NLL change | "
                  "2-sigma coverage shipped / fine-tuned |", "|---|---|---|---|---|---|---|"]
        for name, group in gate["groups"].items():
            metrics = group["metrics"]
            if not metrics:
                lines.append("| %s | %s | | | | | |" % (name, group["predictions"]))
                continue
            mse, nll, cov = metrics["mse"], metrics["nll"], metrics["coverage_2"]
            lines.append("| %s | %d | %.4f | %.4f | %+.0f %% [%+.0f, %+.0f] | %+.3f [%+.3f, %+.3f] | %.2f / %.2f |" % (
                name, group["predictions"], mse["baseline"], mse["candidate"], 100 * mse["relative_change"],
                100 * mse["relative_low"], 100 * mse["relative_high"], nll["difference"], nll["low"], nll["high"],
                cov["baseline"], cov["candidate"]))
        for failure in gate["failures"]:
            lines.append("- fails: %s" % failure)
    swap = summary.get("swap")
    if swap:
        lines += ["", "Swap mid-race %s -> %s: first prediction of the new model %.2f s (wall) after the request, "
                  "largest gap between prediction stamps around it %.0f ms, %d missed periods, %d stand-ins." % (
                      swap["old_model_id"], swap["new_model_id"], swap["latency_wall_s"],
                      1e3 * (swap["max_stamp_gap_s"] or 0.0), swap["missed_periods"], swap["stand_ins_around_swap"])]
    return lines


def plot_gate(summary: dict, path: Path) -> None:
    gate = summary.get("gate")
    if not gate:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [(name, group) for name, group in gate["groups"].items() if group["metrics"]]
    metrics = (("lon_mse", "lon MSE"), ("lat_mse", "lat MSE"), ("mse", "lon+lat MSE"))
    figure, axis = plt.subplots(figsize=(7.5, 3.5))
    width = 0.25
    for offset, (key, label) in enumerate(metrics):
        values = [100 * group["metrics"][key]["relative_change"] for _, group in groups]
        low = [100 * group["metrics"][key]["relative_low"] for _, group in groups]
        high = [100 * group["metrics"][key]["relative_high"] for _, group in groups]
        positions = [i + (offset - 1) * width for i in range(len(groups))]
        axis.bar(positions, values, width, label=label,
                 yerr=[[v - lo for v, lo in zip(values, low)], [hi - v for v, hi in zip(values, high)]], capsize=3)
    axis.axhline(0.0, color="black", linewidth=0.8)
    axis.axhline(-20.0, color="grey", linewidth=0.8, linestyle="--", label="target -20 %")
    axis.set_xticks(range(len(groups)))
    axis.set_xticklabels([name for name, _ in groups], fontsize=8)
    axis.set_ylabel("fine-tuned vs shipped, step 12 (%)")
    axis.set_title("gate: %s" % gate["verdict"])
    axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPOSITORY / "out" / "lifecycle"), help="work directory")
    parser.add_argument("--results", default=str(REPOSITORY / "results" / "lifecycle"), help="figures to commit")
    parser.add_argument("--train-laps", type=int, default=10, help="EV laps recorded for fine-tuning (default 10)")
    parser.add_argument("--heldout-laps", type=int, default=8, help="EV laps recorded and held out (default 8)")
    parser.add_argument("--heldout-races", type=int, default=8)
    parser.add_argument("--rehearsal-races", type=int,
                        help="races per trained policy for rehearsal (default: config/datasets.yaml's, the whole of "
                             "the shipped models' training data)")
    parser.add_argument("--rehearsal-ratio", type=float, default=20.0,
                        help="finetune --rehearsal-ratio (default 20: all of the rehearsal data)")
    parser.add_argument("--laps", type=int, default=2)
    parser.add_argument("--real-time-factor", type=float, default=0.5)
    parser.add_argument("--swap-anyway", action="store_true", help="swap even when the gate failed")
    parser.add_argument("--fresh", action="store_true", help="remove --out first")
    args = parser.parse_args()
    if shutil.which("roslaunch") is None or "ROS_PACKAGE_PATH" not in os.environ:
        raise SystemExit("roslaunch is not available: `make build && source env.sh` first")
    out, results = Path(args.out).resolve(), Path(args.results).resolve()
    if args.fresh:
        shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(["git", "-C", str(REPOSITORY), "rev-parse", "--short", "HEAD"], stdout=subprocess.PIPE,
                            text=True).stdout.strip()
    # a resumed loop keeps the figures of the steps it does not run again (out/summary.json)
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").is_file() else {}
    summary.update(commit=commit, started=time.strftime("%Y-%m-%d %H:%M:%S"), load_average_start=os.getloadavg(),
                   settings=vars(args))
    summary.setdefault("first_started", summary["started"])
    started = time.monotonic()
    bags = step_record(args, out, summary)
    datasets = step_extract(bags, out, summary)
    generated = step_generate(args, out, summary)
    model = step_finetune(args, out, datasets["train"], generated, summary)
    document = step_gate(out, model, datasets, generated, summary)
    if document["verdict"] == "pass" or args.swap_anyway:
        step_swap(args, out, model, summary)
    else:
        log("the gate failed: the fine-tuned model does not race (no swap; --swap-anyway swaps all the same)")
    summary["wall_seconds"] = round(time.monotonic() - started, 1)
    summary["load_average_end"] = os.getloadavg()
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str) + "\n")
    write_results(out, results, summary)
    print("\n".join(summary_lines(summary)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
