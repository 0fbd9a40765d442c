//! `cas-server shadows` end to end on the bunny: Table 7.1's fields in its JSON, hard and soft
//! shadows that agree with one hard query per light ray, and bad lights as clean errors.

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cas-server"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn shadows_reports_table_7_1_and_refuses_bad_lights() {
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/bunny.obj");
    let dir = tempfile::tempdir().unwrap();
    let archive = dir.path().join("bunny.cas");
    let archive = archive.to_str().unwrap();
    let out = run(&["-q", "build", input.to_str().unwrap(), "-o", archive]);
    assert!(out.status.success(), "{}", stderr(&out));

    let out = run(&[
        "shadows",
        archive,
        "--sun",
        "0.4,1,0.3,0.05",
        "--soft",
        "--per-ray",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let nodes = report["nodes"].as_u64().unwrap();
    let queries = report["queries"].as_u64().unwrap();
    assert!(nodes > 1000 && queries * 2 == nodes + 1, "{report}");
    assert!(report["max_depth"].as_u64().unwrap() > 8);
    let runs = report["runs"].as_array().unwrap();
    let modes: Vec<&str> = runs.iter().map(|r| r["mode"].as_str().unwrap()).collect();
    assert_eq!(modes, ["hard", "soft", "soft-per-ray"]);
    for r in runs {
        let lit = r["lit_fraction"].as_f64().unwrap();
        assert!(lit > 0.1 && lit < 0.9, "{r}");
        for field in [
            "tests_per_occluded",
            "tests_per_unoccluded",
            "tests_per_query",
            "seconds",
        ] {
            assert!(r[field].as_f64().is_some(), "{field} missing: {r}");
        }
        assert!(r["tests_per_query"].as_f64().unwrap() > 1.0);
    }
    // The hierarchical soft test gives the per-ray answer for fewer tests.
    assert!(
        report["soft_mean_difference"].as_f64().unwrap() < 0.01,
        "{report}"
    );
    assert!(
        report["soft_test_reduction"].as_f64().unwrap() > 0.5,
        "{report}"
    );

    // Negative coordinates are values, not flags.
    let text = run(&["shadows", archive, "--light", "-0.5,0.5,0.5"]);
    assert!(text.status.success(), "{}", stderr(&text));
    assert!(String::from_utf8_lossy(&text.stdout).contains("tests per query"));

    let cases: Vec<(Vec<&str>, i32, &str)> = vec![
        (vec!["shadows", archive], 1, "--light"),
        (vec!["shadows", archive, "--sun", "0,0,0"], 1, "non-zero"),
        (vec!["shadows", archive, "--light", "1,2"], 2, "3 or 4"),
        (vec!["shadows", archive, "--light", "1,x,2"], 2, "\"x\""),
        (
            vec!["shadows", archive, "--light", "0,1,0", "--soft"],
            1,
            "radius > 0",
        ),
        (
            vec!["shadows", archive, "--light", "NaN,1,0"],
            1,
            "not finite",
        ),
        (
            vec![
                "shadows",
                archive,
                "--light",
                "0,1,0,0.1",
                "--soft",
                "--samples",
                "100000",
            ],
            1,
            "light samples",
        ),
        (
            vec!["shadows", archive, "--light", "0,1,0", "--sun", "0,1,0"],
            2,
            "cannot be used",
        ),
        (
            vec!["shadows", archive, "--light", "0,1,0", "--sigma=-1"],
            1,
            "σ threshold",
        ),
        (
            vec!["shadows", "missing.cas", "--light", "0,1,0"],
            1,
            "missing.cas",
        ),
    ];
    for (args, code, needle) in cases {
        let out = run(&args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}
