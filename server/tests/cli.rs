//! The `cas-server` binary end to end on the Stanford bunny: build, inspect and eval with the
//! JSON field names scripts rely on, `--help` everywhere, and bad arguments as clean errors.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns fail loudly by design

mod bunny_source;

use bunny_source::bunny_obj;

use std::process::{Command, Output};

use serde_json::Value;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cas-server"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn json(out: &Output) -> Value {
    assert!(out.status.success(), "{}", stderr(out));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn num(v: &Value, field: &str) -> f64 {
    v.get(field)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("field {field} missing in {v}"))
}

#[test]
fn help_works_for_every_subcommand() {
    for args in [
        &["--help"][..],
        &["build", "--help"],
        &["inspect", "--help"],
        &["eval", "--help"],
    ] {
        let out = run(args);
        assert!(out.status.success(), "{args:?}: {}", stderr(&out));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("Usage"), "{args:?}: {text}");
    }
    let text = String::from_utf8_lossy(&run(&["build", "--help"]).stdout).into_owned();
    for flag in [
        "--leaf-size",
        "--codebook-sizes",
        "--no-color",
        "--no-beta",
        "--no-point-map",
    ] {
        assert!(text.contains(flag), "build --help lacks {flag}");
    }
}

#[test]
fn bad_arguments_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.cas");
    let not_archive = dir.path().join("not.cas");
    std::fs::write(&not_archive, b"solid bunny\n").unwrap();
    let unknown = dir.path().join("points.unknown");
    std::fs::write(&unknown, b"1 2 3\n").unwrap();
    let out_path = dir.path().join("out.cas");
    let out = out_path.to_str().unwrap();
    let cases: Vec<(Vec<&str>, i32, &str)> = vec![
        (vec![], 2, "Usage"),
        (vec!["build"], 2, "INPUT"),
        (vec!["build", "in.obj"], 2, "--output"),
        (
            vec!["build", "in.obj", "-o", out, "--codebook-sizes", "1,2"],
            2,
            "P,N,C",
        ),
        (
            vec!["build", "in.obj", "-o", out, "--leaf-size", "x"],
            2,
            "leaf-size",
        ),
        (
            vec!["build", unknown.to_str().unwrap(), "-o", out],
            1,
            "points.unknown",
        ),
        (
            vec!["build", "does-not-exist.obj", "-o", out],
            1,
            "does-not-exist.obj",
        ),
        (
            vec!["build", "in.obj", "-o", out, "--pca", "hybrid:0"],
            2,
            "must be 1..=",
        ),
        (
            vec!["build", "in.obj", "-o", out, "--pca", "joint"],
            2,
            "separate, unified or hybrid:LEVEL",
        ),
        (
            vec![
                "build",
                "in.obj",
                "-o",
                out,
                "--kind",
                "differential",
                "--pca",
                "unified",
            ],
            1,
            "--pca applies to statistical points",
        ),
        (vec!["inspect", missing.to_str().unwrap()], 1, "missing.cas"),
        (
            vec!["inspect", not_archive.to_str().unwrap()],
            1,
            "not a .cas archive",
        ),
        (vec!["eval", not_archive.to_str().unwrap()], 2, "--against"),
        (
            vec![
                "eval",
                not_archive.to_str().unwrap(),
                "--against",
                "a.obj",
                "--levels",
                "x",
            ],
            2,
            "levels",
        ),
        (vec!["frobnicate"], 2, "frobnicate"),
    ];
    for (args, code, needle) in cases {
        let out = run(&args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    assert!(!out_path.exists());
    // `serve` names a bad archive once, not once per layer of the error.
    for bad in [&missing, &not_archive] {
        let path = bad.to_str().unwrap();
        let out = bin()
            .env("RUST_BACKTRACE", "0")
            .args(["serve", path, "--no-http", "--tcp", "127.0.0.1:0"])
            .output()
            .unwrap();
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert_eq!(err.matches(path).count(), 1, "{err}");
    }
}

#[test]
fn build_inspect_eval_on_bunny() {
    let Some(input) = bunny_obj() else { return };
    let input = input.to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let archive_path = dir.path().join("bunny.cas");
    let archive = archive_path.to_str().unwrap();
    let out = run(&["-q", "build", input, "-o", archive]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("35947 input points"));

    let info = json(&run(&["inspect", archive, "--json"]));
    assert_eq!(num(&info, "input_points"), 35947.0);
    let (nodes, leaves) = (num(&info, "nodes"), num(&info, "leaves"));
    assert_eq!(nodes, 2.0 * leaves - 1.0, "a full binary tree");
    // Leaves hold fewer than leaf-size (16) points, so there are more than n / 16; balanced
    // splits keep them from being tiny (on average more than 8 points).
    assert!(leaves > 35947.0 / 16.0 && leaves < 35947.0 / 8.0, "{info}");
    let depth = num(&info, "max_depth");
    assert!(depth >= leaves.log2().ceil() && depth <= 40.0, "{info}");
    assert_eq!(num(&info, "bytes_per_node"), 13.0, "bunny has no colour");
    // A 7 K-node tree gets one σ class per 16 nodes at most, not 4096 (startup bytes).
    let classes = num(&info, "codebook_sigma_p");
    assert!(
        classes >= 64.0 && classes <= (nodes / 16.0).ceil(),
        "{info}"
    );
    // The 2-means split is forced back inside 30–70 % (§3.2.1), so no split is worse than
    // 7/3, and the mean is far lower: the thesis reports APR 1.17–1.24 and σAPR 1.06–1.16.
    let (apr, sigma_apr) = (num(&info, "apr"), num(&info, "sigma_apr"));
    assert!((1.0..1.5).contains(&apr), "APR {apr}");
    assert!((1.0..1.5).contains(&sigma_apr), "σAPR {sigma_apr}");
    let bytes = num(&info, "archive_bytes");
    assert_eq!(
        bytes,
        std::fs::metadata(&archive_path).unwrap().len() as f64
    );
    let bpp = num(&info, "bits_per_input_point");
    let expected = (bytes - num(&info, "point_map_bytes")) * 8.0 / 35947.0;
    assert!((bpp - expected).abs() < 1e-9 && bpp > num(&info, "node_bits_per_input_point"));

    let text = run(&["inspect", archive]);
    assert!(text.status.success() && String::from_utf8_lossy(&text.stdout).contains("APR"));

    let eval = json(&run(&["-q", "eval", archive, "--against", input, "--json"]));
    for field in [
        "level",
        "nodes_in_cut",
        "generated_points",
        "rms",
        "psnr_db",
        "psnr_plane_db",
        "psnr_reverse_db",
        "bits_per_vertex",
        "codebook_bytes",
    ] {
        assert!(num(&eval, field).is_finite(), "{field}: {eval}");
    }
    assert_eq!(num(&eval, "level"), depth);
    assert_eq!(num(&eval, "nodes_in_cut"), leaves);
    assert_eq!(num(&eval, "generated_points"), 35947.0);
    assert!(num(&eval, "psnr_db") > 50.0, "{eval}");
    // Distance to a tangent plane never exceeds the distance to the plane's point.
    assert!(
        num(&eval, "psnr_plane_db") > num(&eval, "psnr_db"),
        "{eval}"
    );
    assert!(num(&eval, "psnr_reverse_db") > 40.0, "{eval}");
    assert!((num(&eval, "bits_per_vertex") - leaves * 13.0 * 8.0 / 35947.0).abs() < 1e-9);
    assert!(num(&eval, "codebook_bytes") > 0.0);
    assert!(num(&eval, "normal_error_deg") > 0.0 && num(&eval, "normal_error_deg") < 30.0);
    assert_eq!(
        eval.get("color_psnr_db"),
        Some(&Value::Null),
        "the bunny has no colour"
    );
    assert_eq!(eval.get("pca").and_then(Value::as_str), Some("separate"));
    let unified = json(&run(&[
        "-q",
        "eval",
        archive,
        "--against",
        input,
        "--json",
        "--pca",
        "unified",
    ]));
    assert!(
        num(&unified, "normal_error_deg") < num(&eval, "normal_error_deg"),
        "{unified} {eval}"
    );

    let sweep = run(&[
        "-q",
        "eval",
        archive,
        "--against",
        input,
        "--levels",
        "4,8,leaves",
        "--csv",
    ]);
    assert!(sweep.status.success(), "{}", stderr(&sweep));
    let csv = String::from_utf8_lossy(&sweep.stdout).into_owned();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(csv.starts_with("level,nodes_in_cut,"), "{csv}");

    // Without the point map the file is smaller and eval says it fell back to the whole model.
    let small_path = dir.path().join("small.cas");
    let small = small_path.to_str().unwrap();
    let out = run(&[
        "-q",
        "build",
        input,
        "-o",
        small,
        "--no-point-map",
        "--leaf-size",
        "30",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let info_small = json(&run(&["inspect", small, "--json"]));
    assert_eq!(info_small.get("has_point_map"), Some(&Value::Bool(false)));
    assert!(num(&info_small, "leaves") < leaves && num(&info_small, "archive_bytes") < bytes);
    let eval = json(&run(&["-q", "eval", small, "--against", input, "--json"]));
    assert_eq!(
        eval.get("matching").and_then(Value::as_str),
        Some("whole_model")
    );
    let text = run(&["-q", "eval", small, "--against", input]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("no point map"));
    let refused = run(&["-q", "eval", small, "--against", input, "--pca", "unified"]);
    assert!(!refused.status.success());
    assert!(
        stderr(&refused).contains("no point map"),
        "{}",
        stderr(&refused)
    );
}

/// `--pca hybrid:L` stores the correlations of the inner nodes above depth L; `inspect` counts
/// them and `eval` draws them as built, with better normals than the separate Gaussians.
#[test]
fn hybrid_build_is_inspected_and_evaluated_as_built() {
    let Some(input) = bunny_obj() else { return };
    let input = input.to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hybrid.cas");
    let archive = path.to_str().unwrap();
    let built = run(&["build", input, "-o", archive, "--pca", "hybrid:9"]);
    assert!(built.status.success(), "{}", stderr(&built));
    assert!(String::from_utf8_lossy(&built.stdout).contains("unified)"));
    let info = json(&run(&["inspect", archive, "--json"]));
    // Inner nodes at depths 0..=8: at most 2⁹ − 1, and most of them correlate.
    let unified = num(&info, "unified_nodes");
    assert!(unified > 300.0 && unified < 512.0, "{info}");
    let eval = |pca: &str| {
        json(&run(&[
            "-q",
            "eval",
            archive,
            "--against",
            input,
            "--level",
            "8",
            "--json",
            "--pca",
            pca,
        ]))
    };
    let (as_built, separate) = (eval("as-built"), eval("separate"));
    assert_eq!(
        as_built.get("pca").and_then(Value::as_str),
        Some("as_built")
    );
    assert!(
        num(&as_built, "normal_error_deg") < 0.8 * num(&separate, "normal_error_deg"),
        "{as_built} {separate}"
    );
    assert_eq!(num(&as_built, "psnr_db"), num(&separate, "psnr_db"));
}

#[test]
fn differential_build_and_inspect() {
    let Some(input) = bunny_obj() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bunny-dp.cas");
    let out_s = out.to_str().unwrap();
    let built = run(&[
        "build",
        "--kind",
        "differential",
        input.to_str().unwrap(),
        "-o",
        out_s,
        "--epsilon",
        "0.02",
    ]);
    assert!(built.status.success(), "{}", stderr(&built));
    let text = String::from_utf8_lossy(&built.stdout);
    assert!(text.contains("differential points sampled"), "{text}");
    let v = json(&run(&["inspect", "--json", out_s]));
    let dp = v.get("dp").unwrap();
    let (sampled, kept) = (num(dp, "sampled"), num(dp, "simplified"));
    assert!(kept > 1000.0 && kept < sampled, "{dp}");
    assert!((num(dp, "epsilon") - 0.02).abs() < 1e-6);
    assert!((14.0..15.5).contains(&num(dp, "bytes_per_dp")), "{dp}");
    let text = String::from_utf8_lossy(&run(&["inspect", out_s]).stdout).into_owned();
    assert!(text.contains("after simplification"), "{text}");
    let eval = run(&["-q", "eval", out_s, "--against", input.to_str().unwrap()]);
    assert!(!eval.status.success());
    assert!(
        stderr(&eval).contains("holds differential points"),
        "{}",
        stderr(&eval)
    );
    // Bad DP parameters are clean errors.
    for bad in [&["--epsilon", "0"][..], &["--delta=-1"]] {
        let mut args = vec!["build", "--kind", "differential", input.to_str().unwrap()];
        args.extend_from_slice(&["-o", out_s]);
        args.extend_from_slice(bad);
        let out = run(&args);
        assert!(!out.status.success());
        assert!(
            stderr(&out).contains("must be"),
            "{bad:?}: {}",
            stderr(&out)
        );
    }
}
