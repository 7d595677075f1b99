//! End-to-end tests that drive the `qpath` binary like a user.
//!
//! Index: `plan_*` (planning and scenarios), `bad_*` (bad input: exit 2, one line naming the
//! input, no panic, nothing written), `train_*`, `spec_*` (validate / run / determinism).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn qpath(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qpath"))
        .args(args)
        .output()
        .expect("qpath runs")
}

fn root() -> PathBuf {
    // Read at run time (cargo sets it), so a target folder shared between checkouts cannot point
    // the tests at another checkout's files.
    PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("run through cargo"))
}

fn workshop() -> String {
    root()
        .join("experiments/maps/workshop.map")
        .display()
        .to_string()
}

fn json(output: &Output) -> serde_json::Value {
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("stdout is one JSON object")
}

/// Asserts exit 2 with one stderr line that contains every `needle`, and no panic.
fn assert_bad(output: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    for needle in needles {
        assert!(stderr.contains(needle), "{needle:?} not in {stderr:?}");
    }
}

/// Asserts exit 2 with clap's whole message for an argument error: what is wrong, containing
/// every `needle` (the flag's name, its possible values or range), then the usage or a hint.
fn assert_usage(output: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    // An error, or the usage itself (`qpath` with no command).
    assert!(
        stderr.starts_with("error: ") || stderr.contains("\nUsage: qpath"),
        "{stderr}"
    );
    assert!(
        stderr.contains("Usage: ") || stderr.contains("try '--help'"),
        "usage or hint: {stderr}"
    );
    for needle in needles {
        assert!(stderr.contains(needle), "{needle:?} not in {stderr:?}");
    }
    assert!(output.stdout.is_empty(), "nothing on stdout");
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

#[test]
fn plan_workshop_prints_the_optimal_path() {
    let plan = |options: &[&str]| {
        let workshop = workshop();
        let mut args = vec![
            "plan", "--map", &workshop, "--start", "23,22", "--goal", "9,3",
        ];
        args.extend(options);
        json(&qpath(&args))
    };
    let out = plan(&[]);
    assert_eq!(out["found"], true);
    assert_eq!(out["length"], 43.0);
    let path = out["path"].as_array().unwrap();
    assert_eq!(path.len(), 44);
    assert_eq!(path[0], serde_json::json!([23, 22]));
    assert_eq!(path[43], serde_json::json!([9, 3]));
    for pair in path.windows(2) {
        let d = (pair[0][0].as_i64().unwrap() - pair[1][0].as_i64().unwrap()).abs()
            + (pair[0][1].as_i64().unwrap() - pair[1][1].as_i64().unwrap()).abs();
        assert_eq!(d, 1, "4-connected steps");
    }
    for planner in ["dijkstra", "bfs", "jps"] {
        let other = plan(&["--planner", planner]);
        assert_eq!(other["length"], 43.0, "{planner}");
    }
    // Jump point search plans 8-connected paths (4-connected, it runs A*): the same length as
    // A*'s and Dijkstra's there (up to the order the path's √2s are added in), shorter than the
    // 4-connected 43.
    let diagonal: Vec<f64> = ["astar", "dijkstra", "jps"]
        .iter()
        .map(|planner| {
            plan(&["--connectivity", "8", "--planner", planner])["length"]
                .as_f64()
                .unwrap()
        })
        .collect();
    assert!(
        diagonal.iter().all(|&l| (l - diagonal[0]).abs() < 1e-9),
        "{diagonal:?}"
    );
    assert!(diagonal[0] < 43.0, "{diagonal:?}");
}

/// A reader that stops early (`qpath generate ... | head`) ends the output, not in a panic:
/// the map (over 256 KB) is more than a pipe holds, so the write meets the closed pipe.
#[test]
fn generate_output_to_a_closed_pipe_ends_quietly() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_qpath"))
        .args(["generate", "--family", "maze", "--size", "512x512"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("qpath runs");
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 16];
    std::io::Read::read_exact(&mut stdout, &mut first).unwrap();
    drop(stdout);
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(0), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(first.starts_with(b"type octile"), "{first:?}");
}

#[test]
fn plan_unreachable_goal_is_not_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let map = write(dir.path(), "split.map", "..#..\n..#..\n");
    let out = json(&qpath(&[
        "plan", "--map", &map, "--start", "0,0", "--goal", "4,1",
    ]));
    assert_eq!(
        out,
        serde_json::json!({"found": false, "length": null, "path": []})
    );
}

#[test]
fn plan_scen_matches_movingai() {
    let dir = root().join("experiments/maps/movingai");
    let map = dir.join("random-32-32-20.map").display().to_string();
    let scen = dir
        .join("random-32-32-20-random-1.scen")
        .display()
        .to_string();
    let out = json(&qpath(&["plan", "--map", &map, "--scen", &scen]));
    assert_eq!(out["scenarios"], 409);
    assert_eq!(out["matched"], 409);
    assert!(out["max_abs_error"].as_f64().unwrap() < 1e-6);
    let arena = dir.join("arena.map").display().to_string();
    let bad = qpath(&["plan", "--map", &arena, "--scen", &scen]);
    assert_bad(
        &bad,
        &[
            "random-32-32-20-random-1.scen",
            "scenario 1 is for a 32x32 map",
        ],
    );
}

#[test]
fn validate_reports_size_and_optimal_length() {
    let out = json(&qpath(&[
        "validate",
        "--map",
        &workshop(),
        "--start",
        "23,22",
        "--goal",
        "9,3",
    ]));
    assert_eq!(out["width"], 30);
    assert_eq!(out["height"], 30);
    assert_eq!(out["free_cells"], 636);
    assert_eq!(out["reachable"], true);
    assert_eq!(out["optimal_length"], 43.0);
}

#[test]
fn bad_maps_and_endpoints() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: Vec<(String, Vec<&str>, Vec<&str>)> = vec![
        (
            d.join("missing.map").display().to_string(),
            vec![],
            vec!["missing.map", "No such file"],
        ),
        (
            write(
                d,
                "header.map",
                "type octile\nheight two\nwidth 3\nmap\n...\n",
            ),
            vec![],
            vec!["header.map:2", "height must be a positive integer"],
        ),
        (
            write(
                d,
                "rows.map",
                "type octile\nheight 2\nwidth 3\nmap\n...\n..\n",
            ),
            vec![],
            vec!["rows.map:6", "row has 2 cells, expected 3"],
        ),
        (
            write(d, "char.map", "..x\n...\n"),
            vec![],
            vec!["char.map:1", "unknown cell character 'x'"],
        ),
        (
            write(d, "empty.map", ""),
            vec![],
            vec!["empty.map", "the map is empty"],
        ),
        (
            write(d, "garbage.map", "\u{0}\u{1}\u{2}\u{ff}"),
            vec![],
            vec!["garbage.map"],
        ),
        (
            write(
                d,
                "huge.map",
                "type octile\nheight 999999999\nwidth 999999999\nmap\n",
            ),
            vec![],
            vec!["huge.map", "outside the supported"],
        ),
        (
            write(d, "ok.map", "...\n.#.\n"),
            vec!["--start", "5,0", "--goal", "0,0"],
            vec!["ok.map", "start (5,0) is outside the 3x2 map"],
        ),
        (
            write(d, "ok2.map", "...\n.#.\n"),
            vec!["--start", "1,1", "--goal", "0,0"],
            vec!["ok2.map", "start (1,1) is on an obstacle"],
        ),
    ];
    for (map, extra, needles) in cases {
        let mut args = vec!["plan", "--map", map.as_str()];
        if extra.is_empty() {
            args.extend(["--start", "0,0", "--goal", "1,0"]);
        } else {
            args.extend(extra);
        }
        assert_bad(&qpath(&args), &needles);
    }
    let negative = qpath(&[
        "plan",
        "--map",
        &workshop(),
        "--start=-1,2",
        "--goal",
        "9,3",
    ]);
    assert_eq!(negative.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&negative.stderr).contains("expected X,Y"));
}

#[test]
fn train_prints_the_learned_path() {
    let dir = tempfile::tempdir().unwrap();
    let map = write(dir.path(), "room.map", ".....\n.###.\n.....\n");
    let args = [
        "train",
        "--map",
        &map,
        "--start",
        "0,0",
        "--goal",
        "4,2",
        "--algo",
        "q-learning",
        "--episodes",
        "400",
        "--set",
        "alpha=0.5",
        "--seed",
        "3",
    ];
    let out = json(&qpath(&args));
    assert_eq!(out["algo"], "q-learning");
    assert_eq!(out["optimal_length"], 6.0);
    assert_eq!(out["greedy_path_length"], 6.0);
    assert!(out["converged_episode"].as_u64().unwrap() <= 400);
    let again = json(&qpath(&args));
    assert_eq!(out["env_steps"], again["env_steps"], "a seed fixes the run");
}

#[test]
fn bad_train_arguments() {
    let w = workshop();
    let base = [
        "train",
        "--map",
        w.as_str(),
        "--start",
        "23,22",
        "--goal",
        "9,3",
    ];
    let run = |extra: &[&str]| qpath(&[&base[..], extra].concat());
    assert_bad(
        &run(&["--algo", "deep-q"]),
        &["unknown algorithm \"deep-q\""],
    );
    assert_bad(
        &run(&["--algo", "q-learning", "--set", "alpha=0"]),
        &["alpha", "(0, 1]"],
    );
    assert_bad(
        &run(&["--algo", "q-learning", "--set", "gamma=NaN"]),
        &["gamma"],
    );
    assert_bad(
        &run(&["--algo", "q-learning", "--set", "epsilon=1.5"]),
        &["epsilon"],
    );
    assert_bad(
        &run(&["--algo", "sarsa", "--set", "xi=1"]),
        &["unknown parameter \"xi\" for sarsa"],
    );
    assert_usage(
        &run(&["--algo", "q-learning", "--episodes", "0"]),
        &["--episodes", "from 1 to"],
    );
    assert_bad(
        &run(&[
            "--algo",
            "q-learning",
            "--set",
            "alpha=0.1",
            "--set",
            "alpha=0.2",
        ]),
        &["--set alpha", "given twice"],
    );
}

/// Argument errors reach the user whole (clap's message: what is wrong, the flag, the possible
/// values or range, the usage or a hint), exit 2, and write nothing: wrong, missing, negative,
/// out-of-range and duplicated values of each subcommand's flags.
#[test]
fn bad_arguments_get_clap_whole_message() {
    let w = workshop();
    let w = w.as_str();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out").display().to_string();
    let cases: &[(&[&str], &[&str])] = &[
        (&[], &["Usage: qpath", "Commands:"]),
        (
            &["plan", "--map", "M"],
            &["required arguments", "--start <START>"],
        ),
        (
            &[
                "plan",
                "--map",
                w,
                "--start",
                "1,1",
                "--goal",
                "2,2",
                "--connectivity",
                "6",
            ],
            &["'6'", "--connectivity", "possible values: 4, 8"],
        ),
        (
            &[
                "plan",
                "--map",
                w,
                "--start",
                "1,1",
                "--goal",
                "2,2",
                "--planner",
                "dfs",
            ],
            &["--planner", "possible values"],
        ),
        (
            &["plan", "--map", w, "--start", "1", "--goal", "2,2"],
            &["--start", "X,Y"],
        ),
        (
            &["plan", "--map", w, "--start", "-1,1", "--goal", "2,2"],
            &["--start"],
        ),
        (
            &[
                "plan", "--map", w, "--start", "1,1", "--start", "2,2", "--goal", "3,3",
            ],
            &["--start", "cannot be used multiple times"],
        ),
        (
            &[
                "train",
                "--map",
                w,
                "--algo",
                "q-learning",
                "--episodes",
                "-5",
            ],
            &["--episodes", "'-5'", "from 1 to"],
        ),
        (
            &["train", "--map", w, "--algo", "q-learning", "--seed", "-1"],
            &["--seed", "from 0 to"],
        ),
        (
            &[
                "train",
                "--map",
                w,
                "--algo",
                "q-learning",
                "--step-cap",
                "0",
            ],
            &["--step-cap", "from 1 to"],
        ),
        (
            &[
                "train",
                "--map",
                w,
                "--algo",
                "q-learning",
                "--eval-every",
                "x",
            ],
            &["--eval-every", "from 1 to"],
        ),
        (&["train", "--map", w], &["--algo <ALGO>"]),
        (
            &["bench", "--map", w, "--algo", "q-learning", "--lanes", "0"],
            &["--lanes", "from 1 to"],
        ),
        (
            &["bench", "--map", w, "--algo", "q-learning", "--steps", "-3"],
            &["--steps", "from 1 to"],
        ),
        (
            &[
                "--backend",
                "gpu",
                "bench",
                "--map",
                w,
                "--algo",
                "q-learning",
            ],
            &["--backend", "possible values: auto, scalar, avx2, avx512"],
        ),
        (
            &[
                "--near-zero",
                "fast",
                "train",
                "--map",
                w,
                "--algo",
                "q-learning",
            ],
            &["--near-zero", "possible values: auto, emulated, hardware"],
        ),
        (&["generate", "--family", "random"], &["--size <SIZE>"]),
        (
            &[
                "generate", "--family", "random", "--size", "0x", "--seed", "1",
            ],
            &["--size", "WxH"],
        ),
        (
            &["run", "--threads", "0", "x.toml", "--out", &out],
            &["--threads"],
        ),
        (
            &["run", "x.toml", "--shard", "3/2", "--out", &out],
            &["--shard"],
        ),
        (
            &["reproduce", "--threads", "-2", "--out", &out],
            &["--threads"],
        ),
        (&["merge"], &["required arguments"]),
        (&["solve", "--map", w], &["--algo <ALGO>"]),
        (&["frobnicate"], &["unrecognized subcommand 'frobnicate'"]),
    ];
    for (args, needles) in cases {
        assert_usage(&qpath(args), needles);
        assert!(!Path::new(&out).exists(), "{args:?} wrote {out}");
    }
}

#[test]
fn bench_reports_steps() {
    let out = json(&qpath(&[
        "bench",
        "--map",
        &workshop(),
        "--start",
        "23,22",
        "--goal",
        "9,3",
        "--algo",
        "q-learning",
        "--steps",
        "100000",
    ]));
    assert_eq!(out["env_steps"], 100000);
    assert!(out["ns_per_step"].as_f64().unwrap() > 0.0);
}

/// The exact near-zero paths and the hardware's operators learn the same bits, in one lane, in
/// scalar lanes and in the AVX-512 kernel's eight (where the CPU has it), on a stalled
/// warehouse whose Double Q values turn subnormal: so `--near-zero` changes only the speed.
#[test]
fn near_zero_arithmetic_changes_no_bit_of_what_is_learned() {
    let dir = tempfile::tempdir().unwrap();
    let generated = qpath(&["generate", "--family", "warehouse", "--size", "128x128"]);
    assert!(generated.status.success());
    let map = dir.path().join("warehouse.map");
    std::fs::write(&map, &generated.stdout).unwrap();
    let map = map.to_str().unwrap();
    for (algo, lanes, steps) in [
        ("double-q", "1", "3000000"),
        ("double-q", "8", "24000000"),
        ("expected-sarsa", "2", "3000000"),
        ("sarsa", "2", "3000000"),
        ("dyna-q", "2", "1000000"),
    ] {
        let learned = |arithmetic: &str| {
            let out = json(&qpath(&[
                "--near-zero",
                arithmetic,
                "bench",
                "--map",
                map,
                "--step-cap",
                "20000",
                "--set",
                "alpha=0.5",
                "--algo",
                algo,
                "--lanes",
                lanes,
                "--steps",
                steps,
            ]));
            assert_eq!(out["near_zero"], arithmetic, "{algo}");
            (
                out["q_checksum"].clone(),
                out["subnormal_q"].as_u64().unwrap(),
            )
        };
        let (emulated, subnormals) = learned("emulated");
        assert_eq!(
            learned("hardware"),
            (emulated, subnormals),
            "{algo}, {lanes} lanes"
        );
        if algo == "double-q" {
            assert!(
                subnormals > 0,
                "{lanes} lanes of Double Q reach no subnormal"
            );
        }
    }
}

const SPEC: &str = r#"
name = "tiny"
title = "tiny test spec"
seed = 7
seeds = 3
episodes = 120
eval_every = 20

[environment]
map = "room.map"
start = [0, 0]
goal = [4, 2]
step_cap = 200

[[algorithms]]
name = "q-learning"
params = { alpha = 0.5 }

[[algorithms]]
name = "improved-ql"
label = "iql"
params = { heuristic_use = "penalty", reduction = "safe" }

[outputs]
figures = ["steps", "cost", "path", "ablation"]
recording = true
record_every = 40
"#;

/// `text` with `from` replaced by `to`; fails when `from` is not in it.
fn edit(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "{from:?} is not in the spec text");
    text.replacen(from, to, 1)
}

fn spec_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "room.map", ".....\n.###.\n.....\n");
    write(dir.path(), "tiny.toml", SPEC);
    dir
}

#[test]
fn spec_bad_cases_name_the_file_and_field_and_write_nothing() {
    let dir = spec_dir();
    let d = dir.path();
    // Every field's check is tested in process (`spec::tests`); through the binary, that a bad
    // spec exits 2 with one line naming it and the field, and writes nothing.
    let variants = [
        (
            edit(SPEC, "seeds = 3", "seeds = 3\ncolour = 1"),
            "unknown field `colour`",
        ),
        (
            edit(SPEC, "[\"steps\"", "[\"pie\""),
            "field `outputs.figures`: unknown figure \"pie\"",
        ),
        (
            edit(
                SPEC,
                "[outputs]",
                "[report]\nsections = [\"epilogue\"]\n\n[outputs]",
            ),
            "field `report.sections`: unknown report section \"epilogue\"",
        ),
        (edit(SPEC, "room.map", "split.map"), "unreachable"),
    ];
    write(d, "split.map", "..#..\n..#..\n..#..\n");
    for (i, (text, needle)) in variants.iter().enumerate() {
        let name = format!("bad{i}.toml");
        let spec = write(d, &name, text);
        let out_dir = d.join(format!("out{i}"));
        assert_bad(&qpath(&["validate", &spec]), &[&name, needle]);
        assert_bad(
            &qpath(&["run", &spec, "--out", &out_dir.display().to_string()]),
            &[&name, needle],
        );
        assert!(!out_dir.exists(), "nothing written for {name}");
    }
}

fn file_bytes(dir: &Path, relative: &str) -> Vec<u8> {
    std::fs::read(dir.join(relative)).unwrap_or_else(|e| panic!("{relative}: {e}"))
}

#[test]
fn spec_run_is_identical_across_repeats_and_thread_counts() {
    let dir = spec_dir();
    let spec = dir.path().join("tiny.toml").display().to_string();
    let outs: Vec<PathBuf> = (0..3).map(|i| dir.path().join(format!("out{i}"))).collect();
    for (out, threads) in outs.iter().zip(["1", "2", "2"]) {
        let run = qpath(&[
            "run",
            &spec,
            "--out",
            &out.display().to_string(),
            "--threads",
            threads,
        ]);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
    for table in [
        "tables/tiny_runs.csv",
        "tables/tiny_summary.csv",
        "tables/tiny_episodes.parquet",
        "tables/tiny_evaluations.parquet",
    ] {
        let first = file_bytes(&outs[0], table);
        assert!(!first.is_empty());
        assert_eq!(
            first,
            file_bytes(&outs[1], table),
            "{table}: 1 vs 2 threads"
        );
        assert_eq!(first, file_bytes(&outs[2], table), "{table}: repeat");
    }
    let runs = String::from_utf8(file_bytes(&outs[0], "tables/tiny_runs.csv")).unwrap();
    assert!(
        runs.starts_with(
            "algorithm,seed_index,seed,final_length,optimal_length,converged_episode,env_steps\n"
        ),
        "{runs}"
    );
    assert_eq!(runs.lines().count(), 1 + 2 * 3);
    for figure in ["steps", "cost", "path", "ablation"] {
        for ext in ["png", "svg"] {
            let bytes = file_bytes(&outs[0], &format!("figures/tiny_{figure}.{ext}"));
            assert!(bytes.len() > 1000, "{figure}.{ext} has content");
        }
    }
    let rrd = outs[0].join("recordings/tiny.rrd");
    assert!(std::fs::metadata(&rrd).unwrap().len() > 1000);
    assert!(
        !outs[0].join(".staging-tiny").exists(),
        "staging folder removed"
    );
    // The recording passes the official verifier when the Rerun CLI is installed.
    match Command::new("rerun")
        .args(["rrd", "verify", &rrd.display().to_string()])
        .output()
    {
        Ok(verify) => assert!(
            verify.status.success(),
            "rerun rrd verify: {}",
            String::from_utf8_lossy(&verify.stderr)
        ),
        Err(_) => eprintln!(
            "skipping rrd verify: the rerun CLI is not installed (pip install rerun-sdk==0.36.3)"
        ),
    }
}

/// The columns of a runs table that say how well a learner learned.
fn quality_rows(csv: &str) -> Vec<Vec<String>> {
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// The quality regression gate: the deterministic learning metrics of `tests/specs/quality.toml`
/// must equal `tests/baselines/quality_runs.csv`, row by row. A change prints which learner and
/// seed moved, and whether it got worse; an intended change regenerates the baseline in the same
/// commit with `QPATH_UPDATE_BASELINE=1 cargo test --release --test cli quality`.
#[test]
fn quality_matches_the_committed_baseline() {
    let dir = tempfile::tempdir().unwrap();
    let spec = root()
        .join("tests/specs/quality.toml")
        .display()
        .to_string();
    let run = qpath(&["run", &spec, "--out", &dir.path().display().to_string()]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let measured = String::from_utf8(file_bytes(dir.path(), "tables/quality_runs.csv")).unwrap();
    let baseline_path = root().join("tests/baselines/quality_runs.csv");
    if std::env::var_os("QPATH_UPDATE_BASELINE").is_some() {
        std::fs::write(&baseline_path, &measured).unwrap();
        eprintln!("rewrote {}", baseline_path.display());
        return;
    }
    let baseline = std::fs::read_to_string(&baseline_path).unwrap();
    assert_eq!(
        measured.lines().next(),
        baseline.lines().next(),
        "runs table columns changed"
    );
    let length = |v: &str| v.parse::<f64>().unwrap_or(f64::INFINITY);
    let mut changes = Vec::new();
    for (now, then) in quality_rows(&measured)
        .iter()
        .zip(quality_rows(&baseline).iter())
    {
        if now != then {
            // algorithm, seed_index, seed, final_length, optimal_length, converged_episode, env_steps
            let worse = length(&now[3]) > length(&then[3]) || length(&now[5]) > length(&then[5]);
            changes.push(format!(
                "{} seed {}: final length {} -> {}, converged at {} -> {}, env steps {} -> {}{}",
                now[0],
                now[1],
                then[3],
                now[3],
                then[5],
                now[5],
                then[6],
                now[6],
                if worse { "  (WORSE)" } else { "" }
            ));
        }
    }
    let (now, then) = (quality_rows(&measured).len(), quality_rows(&baseline).len());
    assert_eq!(
        now, then,
        "the quality suite has {now} runs, the baseline {then}"
    );
    assert!(
        changes.is_empty(),
        "learning quality differs from tests/baselines/quality_runs.csv (empty = missing):\n{}\n\
         if intended, rerun with QPATH_UPDATE_BASELINE=1 and commit the baseline",
        changes.join("\n")
    );
}

#[test]
fn spec_run_killed_midway_leaves_previous_outputs_intact() {
    let dir = spec_dir();
    let out = dir.path().join("out");
    let spec = dir.path().join("tiny.toml").display().to_string();
    let out_arg = out.display().to_string();
    assert!(qpath(&["run", &spec, "--out", &out_arg]).status.success());
    let before = file_bytes(&out, "tables/tiny_runs.csv");
    let listing = |dir: &Path| -> Vec<String> {
        let mut names: Vec<String> = walk(dir)
            .into_iter()
            .filter(|p| !p.contains(".staging-"))
            .collect();
        names.sort();
        names
    };
    let files_before = listing(&out);
    // The same spec name, made long enough to be killed while it trains.
    let slow = write(
        dir.path(),
        "slow.toml",
        &edit(SPEC, "episodes = 120", "episodes = 3000000"),
    );
    let mut child = Command::new(env!("CARGO_BIN_EXE_qpath"))
        .args(["run", &slow, "--out", &out_arg])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(400));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the slow run must still be running when killed"
    );
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(
        file_bytes(&out, "tables/tiny_runs.csv"),
        before,
        "previous table untouched"
    );
    assert_eq!(
        listing(&out),
        files_before,
        "no new or missing files outside the staging folder"
    );
    // A rerun cleans the interrupted staging folder and reproduces the same bytes.
    assert!(qpath(&["run", &spec, "--out", &out_arg]).status.success());
    assert_eq!(file_bytes(&out, "tables/tiny_runs.csv"), before);
    assert!(!out.join(".staging-tiny").exists());
}

/// Every file under `dir`, relative, as text.
fn walk(dir: &Path) -> Vec<String> {
    let mut found = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(folder) = pending.pop() {
        for entry in std::fs::read_dir(&folder).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path);
            } else {
                found.push(path.strip_prefix(dir).unwrap().display().to_string());
            }
        }
    }
    found
}

/// The tiny spec with a shuttle across the bottom row and a walker, driven among them.
fn dynamic_spec() -> String {
    edit(
        &edit(SPEC, "step_cap = 200", DYNAMIC),
        "figures = [\"steps\", \"cost\", \"path\", \"ablation\"]",
        "figures = [\"dynamic\"]",
    )
}

const DYNAMIC: &str = r#"step_cap = 200

[[environment.movers]]
name = "shuttle"
route = [[0, 2], [4, 2]]
speed = 0.5

[[environment.movers]]
name = "walker"
random_walk = [4, 0]
speed = 1.0

[dynamic]
budget = 40
avoidance = "next-best"

[[algorithms]]
name = "q-learning"
label = "online"
params = { alpha = 0.5 }
online = true
"#;

/// Runs `spec` whole and in two slices, merges the slices, and checks that every output but
/// the wall times and the recording bytes is identical; returns how many files were compared.
fn assert_shards_merge_to_the_full_run(dir: &Path, spec: &str) -> usize {
    let out = |name: &str| dir.join(name).display().to_string();
    assert!(
        qpath(&["run", spec, "--out", &out("full")])
            .status
            .success()
    );
    // Both slices at once into one folder, as `parallel` or a job array would run them.
    let parts = out("parts");
    let children: Vec<_> = ["1/2", "0/2"]
        .iter()
        .map(|slice| {
            Command::new(env!("CARGO_BIN_EXE_qpath"))
                .args(["run", spec, "--shard", slice, "--out", &parts])
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for child in children {
        let run = child.wait_with_output().unwrap();
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
    let merge = qpath(&["merge", &out("parts"), "--out", &out("merged")]);
    assert!(
        merge.status.success(),
        "{}",
        String::from_utf8_lossy(&merge.stderr)
    );
    let (full, merged) = (dir.join("full"), dir.join("merged"));
    let mut compared = 0;
    for relative in walk(&full) {
        // Wall times differ between any two runs; Rerun stamps its rows with time-based ids;
        // `.qpath/` is the publishing's bookkeeping (manifests, lock), not an output; the
        // reports say how they were made (a run's wall time, or "by qpath merge").
        if relative.contains("_timing.")
            || relative.ends_with(".rrd")
            || relative.starts_with(".qpath/")
            || relative.ends_with(".md")
        {
            continue;
        }
        assert_eq!(
            file_bytes(&full, &relative),
            file_bytes(&merged, &relative),
            "{relative}: merged shards differ from the unsharded run"
        );
        compared += 1;
    }
    assert_eq!(
        full.join("recordings/tiny.rrd").is_file(),
        merged.join("recordings/tiny.rrd").is_file()
    );
    // The merge writes the spec's report too, from every shard's runs.
    let merged_report = std::fs::read_to_string(merged.join("tiny.md")).unwrap();
    assert!(
        merged_report.contains("by `qpath merge` of shards"),
        "{merged_report}"
    );
    assert!(full.join("tiny.md").is_file());
    compared
}

#[test]
fn spec_dynamic_shards_merged_equal_the_unsharded_run() {
    let dir = spec_dir();
    let spec = write(dir.path(), "tiny.toml", &dynamic_spec());
    let compared = assert_shards_merge_to_the_full_run(dir.path(), &spec);
    assert_eq!(
        compared,
        8 + 2 + 1,
        "8 tables (drives, objectives and convergence included), the dynamic figure × 2 formats and its GIF"
    );
}

#[test]
fn spec_shards_merged_equal_the_unsharded_run() {
    let dir = spec_dir();
    let d = dir.path();
    let spec = d.join("tiny.toml").display().to_string();
    let out = |name: &str| d.join(name).display().to_string();
    let compared = assert_shards_merge_to_the_full_run(d, &spec);
    assert_eq!(
        compared,
        6 + 8,
        "6 tables (objectives and convergence included) and 4 figures × 2 formats"
    );
    // Slice j of the 6 jobs (2 learners × 3 seeds) holds every job with index j mod 2.
    let mut parts = walk(&d.join("parts"));
    parts.retain(|relative| !relative.starts_with(".qpath/"));
    parts.sort();
    assert_eq!(parts.len(), 10, "{parts:?}");
    assert!(parts.contains(&"shards/tiny/1-of-2/manifest.json".to_string()));

    // Only one slice: the merge names the missing one and writes nothing.
    let lone = qpath(&[
        "merge",
        &out("parts/shards/tiny/0-of-2"),
        "--out",
        &out("m0"),
    ]);
    assert_bad(&lone, &["missing shard(s) [1] of 2", "tiny"]);
    assert!(!d.join("m0").exists());

    // The same slice twice, a slicing mismatch and an edited spec are refused.
    assert!(
        qpath(&["run", &spec, "--shard", "0/3", "--out", &out("three")])
            .status
            .success()
    );
    let mixed = qpath(&[
        "merge",
        &out("parts/shards/tiny/0-of-2"),
        &out("three"),
        "--out",
        &out("m1"),
    ]);
    assert_bad(&mixed, &["0-of-3", "shard 0/3 in a set of 2 shards"]);
    let copy = d.join("copy");
    std::fs::create_dir(&copy).unwrap();
    for file in ["manifest.json", "runs.parquet"] {
        std::fs::copy(
            d.join("parts/shards/tiny/1-of-2").join(file),
            copy.join(file),
        )
        .unwrap();
    }
    let twice = qpath(&["merge", &out("parts"), &out("copy"), "--out", &out("m1")]);
    assert_bad(&twice, &["shard 1 given twice"]);
    let mixed = qpath(&[
        "merge",
        &out("parts/shards/tiny/1-of-2"),
        &out("three"),
        "--out",
        &out("m1"),
    ]);
    assert_bad(&mixed, &["1-of-2", "shard 1/2 in a set of 3 shards"]);
    write(d, "tiny.toml", &edit(SPEC, "seeds = 3", "seeds = 4"));
    let edited = qpath(&["merge", &out("parts"), "--out", &out("m2")]);
    assert_bad(&edited, &["tiny.toml", "changed since the shards were run"]);
    assert!(!d.join("m1").exists() && !d.join("m2").exists());
}

#[test]
fn bad_shard_arguments() {
    let dir = spec_dir();
    let spec = dir.path().join("tiny.toml").display().to_string();
    for slice in ["2/2", "1", "a/b", "0/0"] {
        let output = qpath(&["run", &spec, "--shard", slice]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{slice}: {stderr}");
        assert!(stderr.contains("expected I/N"), "{slice}: {stderr}");
    }
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let output = qpath(&["merge", &empty.display().to_string()]);
    assert_bad(&output, &["empty", "no shard manifest.json"]);
}

#[test]
fn spec_dynamic_run_drives_every_method_among_the_movers() {
    let dir = spec_dir();
    let spec = write(dir.path(), "tiny.toml", &dynamic_spec());
    let validate = json(&qpath(&["validate", &spec]));
    assert_eq!(validate["movers"], serde_json::json!(["shuttle", "walker"]));
    let out = dir.path().join("out");
    let run = qpath(&["run", &spec, "--out", &out.display().to_string()]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let drives = String::from_utf8(file_bytes(&out, "tables/tiny_drives.csv")).unwrap();
    let mut lines = drives.lines();
    assert_eq!(
        lines.next(),
        Some("method,trained,seed_index,success,reached,collisions,waits,steps,length")
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // 3 learners and 3 planner baselines, 3 traffic seeds each.
    assert_eq!(rows.len(), 6 * 3);
    let methods: Vec<&str> = rows.iter().step_by(3).map(|r| r[0]).collect();
    assert_eq!(
        methods,
        [
            "online",
            "q-learning",
            "iql",
            "dstar-lite",
            "astar",
            "astar-wait"
        ]
    );
    let trained: Vec<&str> = rows.iter().step_by(3).map(|r| r[1]).collect();
    assert_eq!(
        trained,
        [
            "online", "static", "static", "planner", "planner", "planner"
        ]
    );
    for row in &rows {
        let steps: usize = row[7].parse().unwrap();
        assert!(steps <= 40, "{row:?}");
        if row[4] == "true" {
            // The optimal length is 6: a drive that gets there is at least that long.
            assert!(row[8].parse::<f64>().unwrap() >= 6.0, "{row:?}");
        }
    }
    // The static A* path (6 moves) driven blind never waits; waiting adds exactly its waits.
    for row in rows.iter().filter(|r| r[0].starts_with("astar")) {
        assert_eq!((row[4], row[8]), ("true", "6.0"), "{row:?}");
        let (steps, waits): (usize, usize) = (row[7].parse().unwrap(), row[6].parse().unwrap());
        assert_eq!(steps, 6 + waits, "{row:?}");
        if row[0] == "astar" {
            assert_eq!(waits, 0, "{row:?}");
        }
    }
    let summary = String::from_utf8(file_bytes(&out, "tables/tiny_drive_summary.csv")).unwrap();
    assert!(summary.contains("dstar-lite,drive_success,3,"), "{summary}");
    assert!(file_bytes(&out, "figures/tiny_dynamic.png").len() > 1000);
    if let Ok(verify) = Command::new("rerun")
        .args([
            "rrd",
            "verify",
            &out.join("recordings/tiny.rrd").display().to_string(),
        ])
        .output()
    {
        assert!(
            verify.status.success(),
            "{}",
            String::from_utf8_lossy(&verify.stderr)
        );
    }
}

#[test]
fn a_bad_mover_exits_2_naming_the_spec_and_the_mover() {
    // Every mover check is tested in process (`spec::tests::bad_movers_name_the_mover`).
    let dir = spec_dir();
    let d = dir.path();
    let spec = write(
        d,
        "which.toml",
        &edit(
            &dynamic_spec(),
            "random_walk = [4, 0]",
            "random_walk = [9, 0]",
        ),
    );
    let out_dir = d.join("out");
    for args in [
        vec!["validate", spec.as_str()],
        vec!["run", &spec, "--out", out_dir.to_str().unwrap()],
    ] {
        assert_bad(
            &qpath(&args),
            &[
                "which.toml",
                "environment.movers[1]",
                "cell (9,0) is outside the 5x3 map",
            ],
        );
    }
    assert!(!out_dir.exists());
}

/// A map set: two generated warehouses, two learners.
const SET: &str = r#"
name = "tiny"
title = "tiny map set"
seed = 3
seeds = 2
episodes = 150
eval_every = 10

[environment]
step_cap = 2000

[[maps]]
family = "warehouse"
sizes = [[10, 10], [16, 16]]

[[maps]]
family = "random"
density = 0.2
sizes = [[8, 8]]
map_seeds = [1, 2]

[[algorithms]]
name = "q-learning"
params = { alpha = 0.5 }

[[algorithms]]
name = "haql"
params = { alpha = 0.5 }

[outputs]
figures = ["scaling"]
"#;

#[test]
fn spec_map_set_runs_every_map_and_fits_exponents() {
    let dir = tempfile::tempdir().unwrap();
    let spec = write(dir.path(), "tiny.toml", SET);
    let validate = json(&qpath(&["validate", &spec]));
    let maps: Vec<&str> = validate["maps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["map"].as_str().unwrap())
        .collect();
    assert_eq!(
        maps,
        [
            "warehouse-10x10-s0",
            "warehouse-16x16-s0",
            "random0p2-8x8-s1",
            "random0p2-8x8-s2"
        ]
    );
    assert_eq!(validate["jobs"], 4 * 2 * 2);
    let out = dir.path().join("out");
    let run = qpath(&["run", &spec, "--out", &out.display().to_string()]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let table = String::from_utf8(file_bytes(&out, "tables/tiny_scaling.csv")).unwrap();
    let rows: Vec<Vec<&str>> = table
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 4 * 2, "{table}");
    assert_eq!(
        &rows[0][..4],
        ["warehouse-10x10-s0", "warehouse", "10", "10"]
    );
    // The 10×10 warehouse has 78 free cells and its far corners are 18 moves apart.
    assert_eq!((rows[0][4], rows[0][5]), ("78", "18.0"));
    // Q table: 100 states × 4 actions × 8 bytes.
    assert_eq!(rows[0].last(), Some(&"3200"));
    let exponents = String::from_utf8(file_bytes(&out, "tables/tiny_exponents.csv")).unwrap();
    let lines: Vec<&str> = exponents.lines().collect();
    assert_eq!(
        lines[0],
        "family,algorithm,maps_in_fit,exponent,ci95_low,ci95_high,r2"
    );
    // Two warehouse sizes (78 and 192 free cells) are fewer than the four maps an exponent is
    // fitted from (a slope through two points has no interval), and the random maps are all
    // 8×8: the table has its header and no row.
    assert_eq!(lines.len(), 1, "{exponents}");
    for file in [
        "tables/tiny-warehouse-10x10-s0_runs.csv",
        "tables/tiny-random0p2-8x8-s2_summary.csv",
        "tables/tiny_scaling_timing.csv",
        "figures/tiny_scaling.png",
        "figures/tiny_scaling.svg",
    ] {
        assert!(!file_bytes(&out, file).is_empty(), "{file}");
    }
    // Sharded, every map's jobs are sliced; the merge rebuilds the set's outputs too.
    let set_dir = tempfile::tempdir().unwrap();
    let spec = write(set_dir.path(), "tiny.toml", SET);
    let compared = assert_shards_merge_to_the_full_run(set_dir.path(), &spec);
    assert_eq!(
        compared,
        6 * 4 + 6 + 2,
        "6 tables per map (objectives and convergence included), 6 set tables (aggregates and efficiency too), the figure (timing aside)"
    );
}

#[test]
fn bad_map_sets_exit_2_and_a_set_of_absent_optional_maps_has_nothing_to_run() {
    // Every set check is tested in process (`spec::tests::bad_map_sets_name_the_entry`).
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "a.scen",
        "version 1\n0\ta.map\t4\t2\t0\t0\t3\t1\t4.41421356\n",
    );
    let bad = write(
        d,
        "caves.toml",
        &edit(SET, "family = \"warehouse\"", "family = \"caves\""),
    );
    let out_dir = d.join("out");
    assert_bad(
        &qpath(&["run", &bad, "--out", out_dir.to_str().unwrap()]),
        &["caves.toml", "maps[0]", "unknown map family \"caves\""],
    );
    assert!(!out_dir.exists());
    let optional = edit(
        SET,
        "[[maps]]\nfamily = \"warehouse\"\nsizes = [[10, 10], [16, 16]]",
        "[[maps]]\nfile = \"nowhere.map\"\nscen = \"a.scen\"\nbuckets = [0]\noptional = true",
    );
    let optional = edit(
        &optional,
        "[[maps]]\nfamily = \"random\"\ndensity = 0.2\nsizes = [[8, 8]]\nmap_seeds = [1, 2]\n",
        "",
    );
    let optional = write(d, "optional.toml", &optional);
    assert_bad(
        &qpath(&["run", &optional]),
        &["optional.toml", "none of the optional maps"],
    );
}

#[test]
fn spec_movingai_set_takes_scenarios_from_buckets() {
    let shared = root().join("experiments/maps/movingai");
    let dir = tempfile::tempdir().unwrap();
    let entry = format!(
        "[[maps]]\nfile = \"{0}/random-32-32-20.map\"\nscen = \"{0}/random-32-32-20-random-1.scen\"\nbuckets = [2, 7]\nper_bucket = 2",
        shared.display()
    );
    let text = edit(SET, "[environment]\n", "[environment]\nconnectivity = 8\n");
    let text = edit(
        &text,
        "[[maps]]\nfamily = \"warehouse\"\nsizes = [[10, 10], [16, 16]]",
        &entry,
    );
    let text = edit(
        &text,
        "[[maps]]\nfamily = \"random\"\ndensity = 0.2\nsizes = [[8, 8]]\nmap_seeds = [1, 2]\n",
        "",
    );
    let spec = write(dir.path(), "bench.toml", &text);
    let validate = json(&qpath(&["validate", &spec]));
    let maps = validate["maps"].as_array().unwrap();
    assert_eq!(maps.len(), 4);
    // The first scenario of bucket 7: (5,16) -> (31,24), optimal 31.3137085 in the .scen.
    let b7 = &maps[2];
    assert_eq!(b7["map"], "random-32-32-20-b7-0");
    assert_eq!(
        (b7["start"].clone(), b7["goal"].clone()),
        (serde_json::json!([5, 16]), serde_json::json!([31, 24]))
    );
    assert!((b7["optimal_length"].as_f64().unwrap() - 31.3137085).abs() < 1e-6);
    assert_eq!(b7["free_cells"], 819);
}

#[test]
fn generate_prints_a_map_that_validates() {
    let output = qpath(&[
        "generate",
        "--family",
        "warehouse",
        "--size",
        "16x16",
        "--seed",
        "0",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&output.stderr).trim(),
        "endpoints of a [[maps]] set: --start 0,0 --goal 15,15"
    );
    let dir = tempfile::tempdir().unwrap();
    let map = write(
        dir.path(),
        "wh.map",
        &String::from_utf8(output.stdout).unwrap(),
    );
    let report = json(&qpath(&[
        "validate", "--map", &map, "--start", "0,0", "--goal", "15,15",
    ]));
    // The same map as the set member `warehouse-16x16-s0`: 192 free cells, 30 moves corner to corner.
    assert_eq!(
        (report["width"].clone(), report["free_cells"].clone()),
        (16.into(), 192.into())
    );
    assert_eq!(report["optimal_length"], 30.0);
    assert_bad(
        &qpath(&[
            "generate",
            "--family",
            "random",
            "--density",
            "1.5",
            "--size",
            "8x8",
        ]),
        &["density must be in [0, 1), found 1.5"],
    );
    assert_bad(
        &qpath(&["generate", "--family", "maze", "--size", "2x2"]),
        &["maze", "3x3"],
    );
}

#[test]
fn solve_tells_a_wrong_objective_from_slow_learning() {
    let w = workshop();
    let base = [
        "solve", "--map", &w, "--start", "23,22", "--goal", "9,3", "--algo",
    ];
    let solve = |extra: &[&str]| json(&qpath(&[&base[..], extra].concat()));
    let plain = solve(&["q-learning"]);
    assert_eq!(plain["reaches_goal"], true);
    assert_eq!(plain["length"], 43.0);
    assert_eq!(plain["optimal_length"], 43.0);
    // The penalty reading at the weight the specs used: its own optimum stays in the bay.
    let heavy = solve(&["improved-ql", "--set", "heuristic_use=penalty"]);
    assert_eq!(heavy["reaches_goal"], false);
    assert!(heavy["length"].is_null());
    let light = solve(&[
        "improved-ql",
        "--set",
        "heuristic_use=penalty",
        "--set",
        "weight=0.001",
    ]);
    assert_eq!(light["length"], 43.0);
}

#[test]
fn bad_solve_arguments() {
    let w = workshop();
    let base = ["solve", "--map", w.as_str(), "--start", "23,22", "--goal"];
    let run = |extra: &[&str]| qpath(&[&base[..], extra].concat());
    assert_bad(
        &run(&["9,3", "--algo", "deep-q"]),
        &["unknown algorithm \"deep-q\""],
    );
    assert_bad(
        &run(&["9,3", "--algo", "improved-ql", "--set", "weight=-1"]),
        &["weight", "> 0"],
    );
    assert_bad(
        &run(&["0,0", "--algo", "q-learning"]),
        &["goal (0,0) is on an obstacle"],
    );
    assert_bad(
        &qpath(&["solve", "--map", "missing.map", "--algo", "q-learning"]),
        &["missing.map"],
    );
}

#[test]
fn validate_reports_where_always_closer_moves_reach_the_goal() {
    let maps = root().join("experiments/maps");
    let report = |map: &str| {
        let path = maps.join(map).display().to_string();
        json(&qpath(&[
            "validate", "--map", &path, "--start", "23,22", "--goal", "9,3",
        ]))
    };
    let trap = report("workshop.map");
    assert_eq!(trap["descends_to_goal"]["euclidean"]["start_inside"], false);
    let share = trap["descends_to_goal"]["euclidean"]["share"]
        .as_f64()
        .unwrap();
    assert!((share - 188.0 / 636.0).abs() < 1e-12, "{share}");
    // The exact distance always descends: every reachable cell has a closer neighbour.
    assert_eq!(trap["descends_to_goal"]["geodesic"]["share"], 1.0);
    let open = report("workshop-open.map");
    assert_eq!(open["descends_to_goal"]["euclidean"]["start_inside"], true);
    assert_eq!(open["optimal_length"], 33.0);
}

/// What a file of a run's output folder is, as `docs/outputs.md` names it: spec names have no
/// `_`, so a table or figure `NAME_KIND.EXT` is of kind `_KIND`, a recording `NAME.rrd` of kind
/// `.rrd`; other files are named whole (`REPORT.md`).
fn output_kind(file: &str) -> String {
    let (stem, extension) = file.split_once('.').unwrap_or((file, ""));
    match stem.split_once('_') {
        Some((_, kind)) => format!("_{kind}"),
        None if extension == "rrd" => ".rrd".to_string(),
        None => file.to_string(),
    }
}

#[test]
fn reproduce_quick_runs_every_committed_spec_and_docs_name_every_output() {
    let out = tempfile::tempdir().unwrap();
    let dest = out.path().join("report");
    // From the checkout, as the README runs it: the report names spec files by the path given
    // (`experiments/NAME.toml`), the same on every machine, so the snapshot below holds anywhere.
    let run = Command::new(env!("CARGO_BIN_EXE_qpath"))
        .current_dir(root())
        .args(["reproduce", "--quick", "--specs", "experiments", "--out"])
        .arg(&dest)
        .output()
        .expect("qpath runs");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(!stderr.contains("skipping"), "no spec is skipped: {stderr}");
    // Every spec file ran, the MovingAI set with all its maps (3 + 3 + 2 scenario buckets).
    let timing = std::fs::read_to_string(dest.join("tables/reproduce_timing.csv")).unwrap();
    let spec_files = std::fs::read_dir(root().join("experiments"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension() == Some("toml".as_ref()))
        .count();
    assert_eq!(timing.lines().count(), spec_files + 1, "{timing}");
    let movingai_runs = std::fs::read_dir(dest.join("tables"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|f| f.starts_with("movingai-") && f.ends_with("_runs.csv"))
        .count();
    assert_eq!(movingai_runs, 8);
    let docs = std::fs::read_to_string(root().join("docs/outputs.md")).unwrap();
    let mut undocumented = std::collections::BTreeSet::new();
    for folder in ["tables", "figures", "recordings", "."] {
        for entry in std::fs::read_dir(dest.join(folder)).unwrap() {
            let entry = entry.unwrap();
            if entry.file_type().unwrap().is_dir() {
                continue;
            }
            let kind = output_kind(&entry.file_name().into_string().unwrap());
            if !docs.contains(&kind) {
                undocumented.insert(format!("{folder}/{kind}"));
            }
        }
    }
    assert!(
        undocumented.is_empty(),
        "docs/outputs.md does not name {undocumented:?}"
    );
    let report = std::fs::read_to_string(dest.join("REPORT.md")).unwrap();
    report_reads_as_evidence(&report);
    // The whole text but the one line naming the machine and the run: a change of wording or of a
    // number is a change of this snapshot, reviewed in its commit (`cargo insta review`).
    let text: String = report
        .lines()
        .filter(|l| !l.starts_with("Made by qpath"))
        .map(|l| format!("{l}\n"))
        .collect();
    insta::assert_snapshot!("reproduce_quick_report", text);
}

/// What a reader of REPORT.md is promised: the verdicts and the three reproduced figures on the
/// first screen, no line a reader must scroll sideways through, and no share with an interval
/// of zero width.
fn report_reads_as_evidence(report: &str) {
    let lines: Vec<&str> = report.lines().collect();
    let first_screen = lines[..60.min(lines.len())].join("\n");
    assert!(first_screen.contains("## Verdicts"), "{first_screen}");
    for figure in ["fig1_steps.png", "fig2_cost.png", "fig3_dynamic.png"] {
        assert!(
            first_screen.contains(figure),
            "{figure} in the first 60 lines"
        );
    }
    let verdict_rows = lines
        .iter()
        .skip_while(|l| !l.starts_with("| claim | where tested"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .count();
    let declared: usize = std::fs::read_dir(root().join("experiments"))
        .unwrap()
        .map(|e| std::fs::read_to_string(e.unwrap().path()).unwrap_or_default())
        .filter(|text| !text.contains("[[maps]]"))
        .map(|text| text.lines().filter(|l| l.trim() == "[[claims]]").count())
        .sum();
    assert!(
        verdict_rows > declared,
        "every claim of every single-map spec has a row, and each map set adds its own: {verdict_rows} rows, {declared} declared"
    );
    for (number, line) in lines.iter().enumerate() {
        assert!(
            line.chars().count() <= 400,
            "line {} is {} characters long",
            number + 1,
            line.chars().count()
        );
    }
    // A share is printed `P% [LOW, HIGH]`; the two ends differ for every n (Wilson).
    for (at, _) in report.match_indices("% [") {
        let rest = &report[at + 3..];
        let Some(end) = rest.find(']') else { continue };
        let ends: Vec<&str> = rest[..end].split(", ").collect();
        if let [low, high] = ends[..] {
            assert_ne!(
                low,
                high,
                "a zero-width share interval: {}",
                &report[at.saturating_sub(40)..at + 3 + end + 1]
            );
        }
    }
}

/// The learner registry is the one list: every learner it holds has a command-line name that
/// trains, and the lists that step learners for speed or bit-identity take it from the
/// registry or name each learner (the Python package's names are checked against `qpath
/// learners` by its own test, `test_train_takes_every_learner_of_the_registry`).
#[test]
fn every_registered_learner_has_a_cli_name_a_bench_and_a_lanes_test() {
    let listed = json(&qpath(&["learners"]));
    let names: Vec<&str> = listed["learners"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, qpath_algorithms::learner_names().collect::<Vec<_>>());
    let workshop = workshop();
    for name in &names {
        let trained = json(&qpath(&[
            "train",
            "--map",
            &workshop,
            "--start",
            "23,22",
            "--goal",
            "9,3",
            "--algo",
            name,
            "--episodes",
            "2",
        ]));
        assert_eq!(trained["algo"], *name);
    }
    // The instruction-count gate steps every learner's hot loop (`NAME`, `NAME:K`, `NAME@MAP`).
    let gate = std::fs::read_to_string(root().join(".ci/instruction-counts")).unwrap();
    let list = gate
        .split("algos=(")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap();
    let gated: Vec<&str> = list
        .split_whitespace()
        .map(|entry| entry.split([':', '@']).next().unwrap())
        .collect();
    for name in &names {
        assert!(
            gated.contains(name),
            "{name} is not in the instruction-count gate"
        );
    }
    // The lanes test and the criterion bench of every learner iterate the registry.
    for file in [
        "crates/algorithms/tests/learners.rs",
        "crates/algorithms/benches/hot_loops.rs",
    ] {
        let text = std::fs::read_to_string(root().join(file)).unwrap();
        assert!(
            text.contains("in qpath_algorithms::learner_names()"),
            "{file}"
        );
    }
}

/// Input is read strictly, never bent: a coordinate pair is exactly two non-negative integers,
/// a start on its goal is an error (there is no path to plan or learn), `eval_every` past the
/// episodes (with `[quick]` applied too) is an error at `validate`; each one line naming the
/// file and field, exit 2, nothing written.
#[test]
fn bad_inputs_are_rejected_not_bent() {
    let dir = spec_dir();
    let out = dir.path().join("out");
    let cases = [
        (
            edit(SPEC, "start = [0, 0]", "start = [0, 0, 9, 9]"),
            "exactly 2",
        ),
        (
            edit(SPEC, "start = [0, 0]", "start = [0, 0, \"x\"]"),
            "invalid type",
        ),
        (edit(SPEC, "start = [0, 0]", "start = [0]"), "exactly 2"),
        (
            edit(SPEC, "start = [0, 0]", "start = [4, 2]"),
            "same cell (4,2)",
        ),
        (
            edit(SPEC, "eval_every = 20", "eval_every = 500"),
            "`eval_every`",
        ),
        (
            format!("{SPEC}\n[quick]\nepisodes = 10\n"),
            "`quick.eval_every`: 20 is more than the 10 episodes with [quick] applied",
        ),
        (
            edit(
                SPEC,
                "record_every = 40",
                "record_every = 40\n\n[report]\ncompare = [[\"iql\", \"q-learning\", \"x\"]]",
            ),
            "exactly 2 learner labels",
        ),
    ];
    for (text, needle) in cases {
        let spec = write(dir.path(), "bent.toml", &text);
        assert_bad(&qpath(&["validate", &spec]), &["bent.toml", needle]);
        let out_text = out.display().to_string();
        // `run` checks the variant it runs: the smoke-sized one for the `[quick]` case.
        let quick = if needle.contains("[quick]") {
            "--quick"
        } else {
            "--threads=1"
        };
        let run = qpath(&["run", &spec, quick, "--out", &out_text]);
        assert_bad(&run, &["bent.toml", needle]);
        assert!(!out.exists(), "{needle}: nothing written");
    }
    let w = workshop();
    for args in [
        &["plan", "--map", &w, "--start", "9,3", "--goal", "9,3"][..],
        &["validate", "--map", &w, "--start", "9,3", "--goal", "9,3"],
        &[
            "train",
            "--map",
            &w,
            "--start",
            "9,3",
            "--goal",
            "9,3",
            "--algo",
            "q-learning",
        ],
        &[
            "solve",
            "--map",
            &w,
            "--start",
            "9,3",
            "--goal",
            "9,3",
            "--algo",
            "q-learning",
        ],
    ] {
        assert_bad(&qpath(args), &["workshop.map", "same cell (9,3)"]);
    }
    // A one-cell path elsewhere is +0, never -0.
    assert_eq!(
        qpath_algorithms::path_length(&[qpath_environments::Cell::new(1, 1)]).to_bits(),
        0
    );
}

/// Every file under `dir` (but the publishing's lock) with its bytes.
fn folder_bytes(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    walk(dir)
        .into_iter()
        .filter(|relative| relative != ".qpath/lock")
        .map(|relative| {
            let bytes = file_bytes(dir, &relative);
            (relative, bytes)
        })
        .collect()
}

/// A spec's outputs are published as one step: with a directory where one of its figures goes,
/// `run` exits 2 and the output folder keeps every byte it had (no table moved in before the
/// figure failed); a rerun with fewer outputs removes the earlier run's others; a failed run
/// into a new folder leaves no folder.
#[test]
fn a_failed_run_publishes_nothing_and_a_rerun_leaves_no_stale_outputs() {
    let dir = spec_dir();
    let d = dir.path();
    let spec = write(d, "tiny.toml", SPEC);
    let out = d.join("out");
    let out_text = out.display().to_string();
    let run = |spec: &str| qpath(&["run", spec, "--threads", "1", "--out", &out_text]);
    assert!(run(&spec).status.success());
    assert!(out.join("figures/tiny_steps.png").is_file());
    // `run` writes its spec's report as NAME.md, never REPORT.md (reproduce's).
    let report = std::fs::read_to_string(out.join("tiny.md")).unwrap();
    assert!(report.starts_with("# qpath report of `"), "{report}");
    assert!(report.contains("tiny.toml"));
    assert!(!out.join("REPORT.md").exists());
    let first = folder_bytes(&out);
    // A directory in the place of one figure: nothing moves, the folder is as it was.
    std::fs::remove_file(out.join("figures/tiny_ablation.png")).unwrap();
    std::fs::create_dir(out.join("figures/tiny_ablation.png")).unwrap();
    let blocked = folder_bytes(&out);
    let edited = write(d, "tiny.toml", &edit(SPEC, "seed = 7", "seed = 8"));
    assert_bad(
        &run(&edited),
        &["figures/tiny_ablation.png", "is a directory"],
    );
    assert_eq!(folder_bytes(&out), blocked, "no output moved in");
    std::fs::remove_dir(out.join("figures/tiny_ablation.png")).unwrap();
    // A rerun with fewer figures: the earlier run's `cost` and `ablation` figures go.
    let fewer = edit(
        SPEC,
        "figures = [\"steps\", \"cost\", \"path\", \"ablation\"]",
        "figures = [\"steps\", \"path\"]",
    );
    let fewer = write(d, "tiny.toml", &fewer);
    assert!(run(&fewer).status.success());
    let after = folder_bytes(&out);
    assert!(after.contains_key("figures/tiny_steps.png"));
    for gone in [
        "figures/tiny_cost.png",
        "figures/tiny_cost.svg",
        "figures/tiny_ablation.svg",
    ] {
        assert!(first.contains_key(gone), "{gone}");
        assert!(
            !after.contains_key(gone),
            "{gone} is left from the earlier run"
        );
    }
    // A failed run into a folder that did not exist leaves none (here the viewer of `--spawn`
    // cannot start: no `rerun` on an empty PATH).
    let fresh = d.join("fresh");
    let failed = Command::new(env!("CARGO_BIN_EXE_qpath"))
        .args([
            "run",
            &spec,
            "--spawn",
            "--out",
            &fresh.display().to_string(),
        ])
        .env("PATH", "")
        .output()
        .unwrap();
    assert_bad(&failed, &["--spawn", "cannot start the Rerun viewer"]);
    assert!(!fresh.exists(), "a failed run left {}", fresh.display());
}

/// `validate` prints a spec's resource estimate, and `validate` and `run` refuse a spec whose
/// estimated peak exceeds `--max-memory`, saying what to lower, and write nothing.
#[test]
fn specs_that_cannot_fit_the_memory_are_refused_before_they_run() {
    let dir = spec_dir();
    let spec = write(dir.path(), "tiny.toml", SPEC);
    let validated = json(&qpath(&["validate", &spec, "--threads", "2"]));
    let resources = &validated["resources"];
    // The room (15 cells, 4 moves): two distinct objectives solved at once, 60 bytes per pair.
    assert_eq!(resources["objectives_at_once"], 2);
    assert_eq!(resources["solve_bytes"], 2 * 60 * 15 * 4);
    assert_eq!(resources["map_bytes"], 13 * 15 * 4);
    // 2 learners × 3 seeds × 120 episodes × a step cap of 200.
    assert_eq!(resources["env_steps_at_most"], 2 * 3 * 120 * 200);
    let peak = resources["peak_memory_bytes"].as_u64().unwrap();
    assert!(peak >= 2 * 60 * 15 * 4 + 13 * 15 * 4, "{resources}");
    let out = dir.path().join("out");
    for args in [
        vec!["validate", &spec, "--max-memory", "1K"],
        vec![
            "run",
            &spec,
            "--max-memory",
            "1K",
            "--out",
            out.to_str().unwrap(),
        ],
    ] {
        assert_bad(
            &qpath(&args),
            &[
                "tiny.toml",
                "at its peak",
                "more than the 0.0 GiB of --max-memory",
                "lower the map size",
            ],
        );
        assert!(!out.exists());
    }
    assert_usage(
        &qpath(&["validate", &spec, "--max-memory", "lots"]),
        &["--max-memory"],
    );
}

/// `qpath tasks` lists a spec's runs with the seeds the suite's own learners get: fig1's first
/// run is the RNH-QL run of seed 330789969124908578 that the report's training-against-greedy note
/// is about.
#[test]
fn tasks_lists_every_seed_of_a_spec_with_its_derived_seed() {
    let spec = root().join("experiments/fig1.toml").display().to_string();
    let listing = json(&qpath(&["tasks", &spec, "--quick"]));
    let tasks = listing["tasks"].as_array().unwrap();
    assert_eq!(tasks.len(), 3);
    assert_eq!(tasks[0]["seed"], 330_789_969_124_908_578_u64);
    assert_eq!(tasks[0]["start"], serde_json::json!([23, 22]));
    assert_eq!(tasks[0]["goal"], serde_json::json!([9, 3]));
    assert_eq!(tasks[0]["episodes"], 600);
    assert_eq!(tasks[0]["optimal_length"], 43.0);
    assert!(
        tasks[0]["map"]
            .as_str()
            .unwrap()
            .starts_with("type octile\nheight 30\nwidth 30\n")
    );
    assert_eq!(listing["tasks_digest"].as_str().unwrap().len(), 64);
    // A map set lists every map's seeds.
    let set = root()
        .join("experiments/workshops.toml")
        .display()
        .to_string();
    let listing = json(&qpath(&["tasks", &set, "--quick"]));
    assert_eq!(listing["tasks"].as_array().unwrap().len(), 20 * 2);
    let missing = qpath(&["tasks", "no-such-spec.toml"]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("no-such-spec.toml"));
}
