//! Every fuzz target over its committed corpus and over every input that once made it fail
//! (`regressions/<target>/`): none may panic. Also keeps the target list, the corpora and
//! the libFuzzer binaries in step.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries
        .map(|e| e.expect("a readable entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

/// libFuzzer stops an input that allocates past 2 GiB; without a limit here such an input
/// would pass, since Linux hands out untouched memory freely. 6 GiB of address space leaves
/// room for the test binary itself.
fn limit_address_space() {
    let limit = rustix::process::Rlimit {
        current: Some(6 << 30),
        maximum: None,
    };
    rustix::process::setrlimit(rustix::process::Resource::As, limit)
        .expect("the address space limit is set");
}

#[test]
fn every_target_holds_up_on_its_corpus_and_regressions() {
    limit_address_space();
    let mut failures = Vec::new();
    let mut runs = 0;
    for target in cas_fuzz::TARGETS {
        let corpus = files_in(&root().join("corpus").join(target.name));
        assert!(!corpus.is_empty(), "{}: no seed corpus", target.name);
        let regressions = files_in(&root().join("regressions").join(target.name));
        for file in corpus.iter().chain(&regressions) {
            let data = std::fs::read(file).expect("a readable input");
            runs += 1;
            if let Err(panic) = catch_unwind(AssertUnwindSafe(|| (target.run)(&data))) {
                let message = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                    .unwrap_or_default();
                failures.push(format!("{}: {message}", file.display()));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {runs} inputs failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn every_target_has_a_libfuzzer_binary() {
    let manifest = std::fs::read_to_string(root().join("libfuzzer/Cargo.toml")).expect("manifest");
    for target in cas_fuzz::TARGETS {
        let source = root().join(format!("libfuzzer/fuzz_targets/{}.rs", target.name));
        let text = std::fs::read_to_string(&source)
            .unwrap_or_else(|_| panic!("{} is missing", source.display()));
        assert!(
            text.contains(&format!("cas_fuzz::{}(", target.name)),
            "{} does not call its target",
            source.display()
        );
        assert!(
            manifest.contains(&format!("name = \"{}\"", target.name)),
            "libfuzzer/Cargo.toml lacks the binary {}",
            target.name
        );
        assert_eq!(
            cas_fuzz::target(target.name).map(|t| t.name),
            Some(target.name)
        );
    }
}
