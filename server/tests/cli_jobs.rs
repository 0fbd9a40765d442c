//! `cas-server build` as subtree jobs in separate processes: plan, the subtree jobs (two at
//! once, out of order), assembly; the archive equals the one-shot build's bytes. A build whose
//! work folder already holds a plan and some finished subtrees resumes from them.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns fail loudly by design

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cas-server"))
}

fn ok(out: Output, what: &str) -> String {
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn scan() -> Option<PathBuf> {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/lidar/autzen-trim.laz");
    if path.exists() {
        Some(path)
    } else {
        println!("{} not found; skipping", path.display());
        None
    }
}

fn subtree_count(plan_text: &str) -> usize {
    plan_text
        .split_whitespace()
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no job count in {plan_text:?}"))
}

#[test]
fn steps_in_separate_processes_give_the_one_shot_archive() {
    let Some(input) = scan() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let one_shot = tmp.path().join("one.cas");
    let jobs = tmp.path().join("jobs.cas");
    let work = tmp.path().join("work");
    let input = input.to_str().unwrap();
    let work_s = work.to_str().unwrap();
    ok(
        bin()
            .args(["build", input, "-o", one_shot.to_str().unwrap()])
            .output()
            .unwrap(),
        "one-shot build",
    );
    let plan = ok(
        bin()
            .args([
                "build",
                input,
                "--plan",
                "--work-dir",
                work_s,
                "--subtree-points",
                "8192",
            ])
            .output()
            .unwrap(),
        "plan",
    );
    let n = subtree_count(&plan);
    assert!(n >= 4, "{plan}");
    // Two jobs at a time, last first.
    let mut k = n;
    while k > 0 {
        let batch: Vec<usize> = (k.saturating_sub(2)..k).rev().collect();
        let children: Vec<_> = batch
            .iter()
            .map(|j| {
                bin()
                    .args(["build", "--work-dir", work_s, "--subtree", &j.to_string()])
                    .stdout(std::process::Stdio::piped())
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for child in children {
            ok(child.wait_with_output().unwrap(), "subtree job");
        }
        k = k.saturating_sub(2);
    }
    let out = bin()
        .args(["build", "--work-dir", work_s, "--subtree", &n.to_string()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not in the plan"));
    ok(
        bin()
            .args([
                "build",
                "--work-dir",
                work_s,
                "--assemble",
                "-o",
                jobs.to_str().unwrap(),
            ])
            .output()
            .unwrap(),
        "assemble",
    );
    assert_eq!(
        std::fs::read(&one_shot).unwrap(),
        std::fs::read(&jobs).unwrap()
    );
}

#[test]
fn a_build_resumes_from_its_finished_subtrees() {
    let Some(input) = scan() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path().join("work");
    let (input, work_s) = (input.to_str().unwrap(), work.to_str().unwrap());
    let args = [
        "build",
        input,
        "--work-dir",
        work_s,
        "--subtree-points",
        "16384",
    ];
    // As a build killed after its plan and its first subtree job leaves the folder.
    ok(bin().args(args).arg("--plan").output().unwrap(), "plan");
    ok(
        bin()
            .args(["build", "--work-dir", work_s, "--subtree", "0"])
            .output()
            .unwrap(),
        "subtree 0",
    );
    let resumed = tmp.path().join("resumed.cas");
    let out = bin()
        .args(args)
        .args(["-o", resumed.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let stdout = ok(out, "resumed build");
    assert!(
        stderr.contains("resuming the plan") && stderr.contains(": 1 of "),
        "{stderr}"
    );
    // Neither the import nor the plan ran again.
    assert!(stdout.contains("phases: subtree jobs"), "{stdout}");
    // The folder is emptied once the archive is out.
    assert!(!work.join("plan.bin").exists());

    let fresh = tmp.path().join("fresh.cas");
    ok(
        bin()
            .args([
                "build",
                input,
                "-o",
                fresh.to_str().unwrap(),
                "--subtree-points",
                "16384",
            ])
            .output()
            .unwrap(),
        "fresh job build",
    );
    assert_eq!(
        std::fs::read(&resumed).unwrap(),
        std::fs::read(&fresh).unwrap()
    );
    // The temporary work folder beside the output is gone.
    let left: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".cas-build-"))
        .collect();
    assert!(left.is_empty(), "{left:?}");

    // A plan for other settings is not taken for this build's.
    ok(bin().args(args).arg("--plan").output().unwrap(), "plan");
    let out = bin()
        .args([
            "build",
            input,
            "--work-dir",
            work_s,
            "--subtree-points",
            "32768",
            "-o",
        ])
        .arg(tmp.path().join("other.cas"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("other inputs or settings"));
}

fn psnr_by_level(archive: &Path, input: &str) -> Vec<(String, f64)> {
    let out = ok(
        bin()
            .args(["eval", archive.to_str().unwrap(), "--against", input])
            .args(["--levels", "8,10,12,leaves", "--json"])
            .output()
            .unwrap(),
        "eval",
    );
    let rows: serde_json::Value = serde_json::from_str(&out).unwrap();
    rows.as_array()
        .unwrap()
        .iter()
        .map(|r| (r["level"].to_string(), r["psnr_db"].as_f64().unwrap()))
        .collect()
}

#[test]
fn a_scan_imported_in_tiles_builds_the_same_model() {
    let Some(input) = scan() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let input = input.to_str().unwrap();
    let build = |name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        let result = bin()
            .args(["build", input, "-o", out.to_str().unwrap()])
            .args(extra)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&result.stderr).into_owned();
        ok(result, name);
        (out, stderr)
    };
    let (memory, _) = build("memory.cas", &[]);
    // One tile: the same normals, so the same archive.
    let (one, log) = build("one-tile.cas", &["--memory-limit", "1G"]);
    assert!(log.contains("tiles=1 "), "{log}");
    assert_eq!(
        std::fs::read(&memory).unwrap(),
        std::fs::read(&one).unwrap()
    );
    // Many tiles: normals near tile edges come from the halo; the model is as good.
    let (many, log) = build("tiles.cas", &["--memory-limit", "4M"]);
    let tiles: usize = log
        .split("tiles=")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("{log}"));
    assert!(tiles >= 8, "{log}");
    let reference = psnr_by_level(&memory, input);
    let tiled = psnr_by_level(&many, input);
    assert_eq!(reference.len(), tiled.len());
    for ((level, a), (_, b)) in reference.iter().zip(&tiled) {
        assert!(
            (a - b).abs() <= 0.2,
            "level {level}: {a} dB in memory, {b} dB in tiles"
        );
    }
    // No tile or work file is left beside the output.
    let left: Vec<String> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !n.ends_with(".cas"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn tiles_refuse_object_scans_and_limits_below_the_plan() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/lidar");
    let lion = root.join("lion-takanawa.copc.laz");
    let Some(trim) = scan() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x.cas");
    if lion.exists() {
        // A statue: its normals point out of the whole model, which tiles cannot see.
        let result = bin()
            .args(["build", lion.to_str().unwrap(), "-o", out.to_str().unwrap()])
            .args(["--memory-limit", "64M"])
            .output()
            .unwrap();
        assert!(!result.status.success());
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert!(
            stderr.contains("object scan") && stderr.contains("without --memory-limit"),
            "{stderr}"
        );
    }
    let result = bin()
        .args(["build", trim.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--memory-limit", "1M"])
        .output()
        .unwrap();
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("raise --memory-limit"), "{stderr}");
    for bad in ["0", "-3G", "12Q", "G"] {
        let result = bin()
            .args(["build", trim.to_str().unwrap(), "-o", out.to_str().unwrap()])
            .arg(format!("--memory-limit={bad}"))
            .output()
            .unwrap();
        assert!(!result.status.success(), "{bad}");
        assert!(
            String::from_utf8_lossy(&result.stderr).contains("size"),
            "{bad}"
        );
    }
    assert!(!out.exists());
}
