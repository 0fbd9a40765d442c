//! Byte-level access to `.cas` files for the archive tests: the section table read by the
//! documented layout, and rewriting checksums so a test can damage a section in ways only the
//! semantic checks can catch.
#![allow(dead_code, clippy::unwrap_used)]

const HEADER_BYTES: usize = 32;
const ROW_BYTES: usize = 24;

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
}

fn u64_at(bytes: &[u8], at: usize) -> usize {
    u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize
}

fn section_count(bytes: &[u8]) -> usize {
    u32_at(bytes, 16) as usize
}

/// Section table rows (id, offset, length).
pub fn sections(bytes: &[u8]) -> Vec<(u32, u64, u64)> {
    (0..section_count(bytes))
        .map(|k| {
            let row = HEADER_BYTES + ROW_BYTES * k;
            (
                u32_at(bytes, row),
                u64_at(bytes, row + 8) as u64,
                u64_at(bytes, row + 16) as u64,
            )
        })
        .collect()
}

/// Byte position of section `id`'s table row.
pub fn section_row(bytes: &[u8], id: u32) -> usize {
    (0..section_count(bytes))
        .map(|k| HEADER_BYTES + ROW_BYTES * k)
        .find(|&row| u32_at(bytes, row) == id)
        .unwrap()
}

/// (offset, length) of section `id`.
pub fn section(bytes: &[u8], id: u32) -> (usize, usize) {
    let row = section_row(bytes, id);
    (u64_at(bytes, row + 8), u64_at(bytes, row + 16))
}

/// Recomputes every section's crc32 and the header crc.
pub fn fix_crcs(bytes: &mut [u8]) {
    let count = section_count(bytes);
    for k in 0..count {
        let row = HEADER_BYTES + ROW_BYTES * k;
        let (offset, length) = (u64_at(bytes, row + 8), u64_at(bytes, row + 16));
        let crc = crc32fast::hash(&bytes[offset..offset + length]);
        bytes[row + 4..row + 8].copy_from_slice(&crc.to_le_bytes());
    }
    let table_end = HEADER_BYTES + ROW_BYTES * count;
    let mut hasher = crc32fast::Hasher::new();
    hasher.update(&bytes[0..20]);
    hasher.update(&bytes[24..32]);
    hasher.update(&bytes[HEADER_BYTES..table_end]);
    let crc = hasher.finalize();
    bytes[20..24].copy_from_slice(&crc.to_le_bytes());
}

/// Rewrites u32 number `index` of section `id` and fixes the checksums.
pub fn patch_u32_with_valid_crcs(bytes: &mut [u8], id: u32, index: usize, value: u32) {
    let (offset, _) = section(bytes, id);
    let at = offset + 4 * index;
    bytes[at..at + 4].copy_from_slice(&value.to_le_bytes());
    fix_crcs(bytes);
}
