//! The container's entry point (`deploy/entrypoint.sh`) with a stand-in `cas-server` that
//! prints its arguments: the mounted archives are served when there are any, the demo
//! models otherwise, always with the browser client, and extra arguments are passed on.

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

fn run(models: &Path, demo: &Path, bin: &Path, extra: &[&str]) -> (String, String) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/entrypoint.sh");
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let out = Command::new("sh")
        .arg(script)
        .args(extra)
        .env("PATH", path)
        .env("CAS_MODELS_DIR", models)
        .env("CAS_DEMO_DIR", demo)
        .env("CAS_WEB_DIR", "/srv/web")
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    (
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

#[test]
fn mounted_archives_are_served_else_the_demo_models() {
    let dir = tempfile::tempdir().unwrap();
    let (models, demo, bin) = (
        dir.path().join("models"),
        dir.path().join("demo"),
        dir.path().join("bin"),
    );
    for d in [&models, &demo, &bin] {
        std::fs::create_dir(d).unwrap();
    }
    let fake = bin.join("cas-server");
    std::fs::write(&fake, "#!/bin/sh\necho \"$@\"\n").unwrap();
    Command::new("chmod").arg("+x").arg(&fake).status().unwrap();
    for name in ["bunny.cas", "bunny-dp.cas"] {
        std::fs::write(demo.join(name), b"").unwrap();
    }

    let (args, note) = run(&models, &demo, &bin, &["--max-clients", "4"]);
    let d = demo.display();
    assert_eq!(
        args.trim(),
        format!(
            "serve {d}/bunny-dp.cas {d}/bunny.cas --tcp 0.0.0.0:7878 --http 0.0.0.0:8080 \
             --static /srv/web --max-clients 4"
        )
    );
    assert!(note.contains("serving the demo models"), "{note}");

    std::fs::write(models.join("lion.cas"), b"").unwrap();
    std::fs::write(models.join("notes.txt"), b"").unwrap();
    let (args, note) = run(&models, &demo, &bin, &[]);
    assert_eq!(
        args.trim(),
        format!(
            "serve {}/lion.cas --tcp 0.0.0.0:7878 --http 0.0.0.0:8080 --static /srv/web",
            models.display()
        )
    );
    assert!(note.is_empty(), "{note}");
}
