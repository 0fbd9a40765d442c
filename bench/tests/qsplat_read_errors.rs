//! The QSplat reader on damaged and arbitrary bytes: a typed error for each way a `.qs` file
//! can be wrong, comment fragments read and skipped, and no panic on truncated prefixes or a
//! few thousand deterministic mutations of real files.

use std::path::{Path, PathBuf};

use cas_bench::qsplat::{QsError, QsModel};

fn data_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/peers/qsplat");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "note: {} is missing; QSplat data tests skipped",
            dir.display()
        );
        None
    }
}

fn read(name: &str) -> Option<Vec<u8>> {
    let path = data_dir()?.join(format!("{name}.qs"));
    Some(std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
}

fn set_i32(bytes: &mut [u8], at: usize, value: i32) {
    bytes[at..at + 4].copy_from_slice(&value.to_be_bytes());
}

fn comment_fragment(text: &str) -> Vec<u8> {
    let mut body = text.as_bytes().to_vec();
    body.resize(body.len().div_ceil(4) * 4, 0);
    let mut f = b"QSplat11".to_vec();
    f.extend_from_slice(&(20 + body.len() as i32).to_be_bytes());
    f.extend_from_slice(&0i32.to_be_bytes());
    f.extend_from_slice(&2u32.to_be_bytes());
    f.extend_from_slice(&body);
    f
}

fn parse_err(bytes: &[u8]) -> QsError {
    match QsModel::parse(bytes) {
        Ok(_) => panic!("parsed a damaged file"),
        Err(e) => {
            // Every error has a message naming what went wrong.
            assert!(!e.to_string().is_empty());
            e
        }
    }
}

#[test]
fn damaged_files_give_typed_errors() {
    let Some(good) = read("bunny") else { return };
    let model = QsModel::parse(&good).unwrap();
    let damaged = |edit: &dyn Fn(&mut Vec<u8>)| {
        let mut b = good.clone();
        edit(&mut b);
        parse_err(&b)
    };
    assert!(matches!(parse_err(&[]), QsError::NoTree));
    assert!(matches!(
        damaged(&|b| b[0] = b'X'),
        QsError::BadMagic { at_byte: 0, .. }
    ));
    assert!(matches!(
        damaged(&|b| b[6..8].copy_from_slice(b"10")),
        QsError::UnsupportedVersion { .. }
    ));
    assert!(matches!(
        damaged(&|b| b.truncate(b.len() - 1)),
        QsError::Truncated {
            what: "fragment",
            ..
        }
    ));
    assert!(matches!(
        damaged(&|b| b.truncate(30)),
        QsError::Truncated { .. }
    ));
    assert!(matches!(
        damaged(&|b| set_i32(b, 8, 42)),
        QsError::BadFragmentLength { .. }
    ));
    assert!(matches!(
        damaged(&|b| set_i32(b, 8, -4)),
        QsError::BadFragmentLength { .. }
    ));
    // A fragment length that ends before the tree does.
    let short = (good.len() - 8) as i32;
    assert!(matches!(
        damaged(&|b| set_i32(b, 8, short)),
        QsError::Truncated { .. }
    ));
    assert!(matches!(
        damaged(&|b| set_i32(b, 12, 7)),
        QsError::LeafCountMismatch { header: 7, .. }
    ));
    assert!(matches!(
        damaged(&|b| set_i32(b, 12, -1)),
        QsError::BadLeafCount { .. }
    ));
    assert!(matches!(
        damaged(&|b| set_i32(b, 16, 4)),
        QsError::UnknownOptions { .. }
    ));
    assert!(matches!(
        damaged(&|b| set_i32(b, 32, f32::NAN.to_bits() as i32)),
        QsError::BadRootSphere { .. }
    ));
    assert!(matches!(
        damaged(&|b| set_i32(b, 32, 0)),
        QsError::BadRootSphere { .. }
    ));
    for count in [0, 5, -1] {
        assert!(matches!(
            damaged(&|b| set_i32(b, 36, count)),
            QsError::RootChildCount { .. }
        ));
    }
    // The root group's offset word (byte 40) is 20: itself plus four 4-byte records.
    assert_eq!(i32::from_be_bytes(good[40..44].try_into().unwrap()), 20);
    assert!(matches!(
        damaged(&|b| set_i32(b, 40, 24)),
        QsError::BadOffset {
            at_byte: 40,
            offset_bytes: 24,
            expected_bytes: 20
        }
    ));
    for bad in [1 << 30, -100, 0] {
        assert!(matches!(
            damaged(&|b| set_i32(b, 40, bad)),
            QsError::OffsetOutOfRange { .. }
        ));
    }
    // An offset deeper in the file: the first group with an offset word after the root's.
    let deep = model.nodes()[1..]
        .iter()
        .find(|n| n.group_has_offset)
        .unwrap()
        .group_at_byte as usize;
    assert!(matches!(
        damaged(&|b| b[deep + 3] ^= 4),
        QsError::BadOffset { .. }
    ));
    // The first record's sphere code past the codebook.
    assert!(matches!(
        damaged(&|b| {
            let word = (8191u16 << 3) | u16::from(b[45] & 7);
            b[44..46].copy_from_slice(&word.to_be_bytes());
        }),
        QsError::InvalidSphereCode {
            at_byte: 44,
            code: 8191,
            ..
        }
    ));
    // A leaf record that claims grandchildren: the first leaf child of a leaf-only group.
    let owner = model
        .nodes()
        .iter()
        .find(|n| !n.is_leaf() && !n.group_has_offset)
        .unwrap();
    let leaf_record = owner.group_at_byte as usize;
    assert_eq!(good[leaf_record + 1] & 3, 0);
    assert!(matches!(
        damaged(&|b| b[leaf_record + 1] |= 4),
        QsError::LeafWithGrandchildren { .. }
    ));
    // Clearing the root's first child's grandchildren bit leaves its group without a word the
    // layout needs: some error, never a panic.
    assert!(good[45] & 4 != 0);
    let _ = damaged(&|b| b[45] &= !4);
    // Trailing bytes, whole or partial.
    assert!(matches!(
        damaged(&|b| b.extend_from_slice(&[0; 4])),
        QsError::TrailingGarbage { count_bytes: 4, .. }
    ));
    assert!(matches!(
        damaged(&|b| b.extend_from_slice(b"QSpl")),
        QsError::TrailingGarbage { .. }
    ));
    assert!(matches!(
        damaged(&|b| b.extend_from_slice(b"QSplat11")),
        QsError::Truncated { .. }
    ));
    // Four bytes inside the fragment past the tree are more than padding.
    assert!(matches!(
        damaged(&|b| {
            let len = b.len() as i32 + 4;
            set_i32(b, 8, len);
            b.extend_from_slice(&[0; 4]);
        }),
        QsError::UnusedBytes { count_bytes: 4, .. }
    ));
    let mut twice = good.clone();
    twice.extend_from_slice(&good);
    assert!(matches!(parse_err(&twice), QsError::MultipleTrees { .. }));
    let comment_only = comment_fragment("just words");
    assert!(matches!(parse_err(&comment_only), QsError::NoTree));
}

#[test]
fn comment_fragments_are_read_and_skipped() {
    let Some(good) = read("bunny") else { return };
    let plain = QsModel::parse(&good).unwrap();
    let before = comment_fragment("made by qsplat_make");
    let after = comment_fragment("a second comment, 35 bytes long...");
    let mut bytes = before.clone();
    bytes.extend_from_slice(&good);
    bytes.extend_from_slice(&after);
    let model = QsModel::parse(&bytes).unwrap();
    assert_eq!(
        model.comments(),
        ["made by qsplat_make", "a second comment, 35 bytes long..."]
    );
    assert_eq!(model.fragment_at_byte(), before.len());
    assert_eq!(model.counts(), plain.counts());
    assert_eq!(model.tree_bytes(), plain.tree_bytes());
    assert_eq!(model.file_bytes(), bytes.len());
    // Same tree, its groups shifted by the comment.
    for (a, b) in model.nodes().iter().zip(plain.nodes()) {
        assert_eq!(a.center, b.center);
        if !a.is_leaf() {
            assert_eq!(
                a.group_at_byte as usize,
                b.group_at_byte as usize + before.len()
            );
        }
    }
}

/// xorshift64*: deterministic, no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Arbitrary bytes never panic: every proper prefix of a real file is refused, and a few
/// thousand mutations only ever return Ok or Err.
#[test]
fn arbitrary_bytes_never_panic() {
    for name in ["bunny", "laurana"] {
        let Some(good) = read(name) else { return };
        let prefixes = (0..256)
            .chain((256..good.len()).step_by(997))
            .chain([good.len() - 1]);
        for len in prefixes {
            assert!(
                QsModel::parse(&good[..len]).is_err(),
                "{name}: prefix {len}"
            );
        }
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ good.len() as u64);
        let mut accepted = 0;
        for _ in 0..1500 {
            let mut b = good.clone();
            for _ in 0..1 + rng.below(4) {
                // Half the edits hit the header and the top groups, where they matter most.
                let at = if rng.below(2) == 0 {
                    rng.below(256)
                } else {
                    rng.below(b.len())
                };
                b[at] = match rng.below(3) {
                    0 => b[at] ^ (1 << rng.below(8)),
                    1 => rng.next() as u8,
                    _ => 0xff,
                };
            }
            match rng.below(10) {
                0 => b.truncate(rng.below(b.len())),
                1 => b.extend((0..rng.below(9)).map(|_| rng.next() as u8)),
                _ => {}
            }
            if let Ok(model) = QsModel::parse(&b) {
                accepted += 1;
                // What parses is whole: its counts add up.
                let c = model.counts();
                assert_eq!(c.leaves + c.interior, c.nodes);
            }
        }
        eprintln!("{name}: {accepted} of 1500 mutations still parse");
    }
}
