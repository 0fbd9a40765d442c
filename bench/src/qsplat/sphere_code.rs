//! The 13-bit sphere codebook of QSplat 1.0 (`qsplat_spherequant.cpp`): a child's bounding
//! sphere is stored as an index into a fixed table of cubes on a 13-step grid over its parent's
//! cube [-r, r]³, each table entry a centre offset and a radius in units of the parent's radius.
//! The decoded child is always measured from the parent's *decoded* sphere, because the encoder
//! overwrote each node with its decoded sphere before coding its children.

use std::sync::OnceLock;

/// Grid steps across the parent's cube.
pub const GRID_STEPS: u32 = 13;
/// Codes the table defines; 13-bit codes at or above this one have no entry.
pub const CODEBOOK_LEN: usize = 7621;

/// One codebook entry: centre offset and radius, both in units of the parent's radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereEntry {
    pub offset: [f32; 3],
    pub radius: f32,
}

/// The table in index order. The entry order (size outermost, then x, y, z with z fastest)
/// *is* the code, so it must follow the original loops exactly; the arithmetic is f32 like the
/// original so that entries on the rejection boundary fall the same way.
pub fn codebook() -> &'static [SphereEntry] {
    static TABLE: OnceLock<Vec<SphereEntry>> = OnceLock::new();
    TABLE.get_or_init(build)
}

fn build() -> Vec<SphereEntry> {
    let n = GRID_STEPS;
    let one_nth = 1.0f32 / n as f32;
    let sqrt3 = 3.0f32.sqrt();
    let mut table = Vec::with_capacity(CODEBOOK_LEN);
    for size in 1..=n {
        for x in 0..=(n - size) {
            for y in 0..=(n - size) {
                for z in 0..=(n - size) {
                    let coord = |i: u32| (size + 2 * i) as f32 * one_nth - 1.0;
                    let offset = [coord(x), coord(y), coord(z)];
                    let radius = size as f32 * one_nth;
                    let dist_sq = offset.iter().map(|c| c * c).sum::<f32>();
                    // A cube whose centre lies this far out cannot hold a child of a sphere
                    // of radius 1, so the table spends no code on it.
                    let reach = 1.0 + sqrt3 * radius;
                    if dist_sq > reach * reach {
                        continue;
                    }
                    table.push(SphereEntry { offset, radius });
                }
            }
        }
    }
    table
}

/// Decodes a child sphere from its 13-bit code and the parent's decoded sphere, computed as
/// the original does (`parent + parent_radius · entry` in f32). `None` for a code past the
/// table, which the original would have read from uninitialised memory.
pub fn decode(code: u16, parent_center: [f32; 3], parent_radius: f32) -> Option<([f32; 3], f32)> {
    let entry = codebook().get(usize::from(code))?;
    let center = [0, 1, 2].map(|i| parent_center[i] + parent_radius * entry.offset[i]);
    Some((center, parent_radius * entry.radius))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_has_the_documented_size() {
        assert_eq!(codebook().len(), CODEBOOK_LEN);
        // 13-bit codes leave 571 unused.
        assert_eq!(8192 - CODEBOOK_LEN, 571);
    }

    #[test]
    fn first_and_last_entries() {
        let t = codebook();
        // The finest cubes come first.
        let first = t[0];
        assert!((first.radius - 1.0 / 13.0).abs() < 1e-6);
        // The last entry is the whole parent cube: centre 0, radius 1.
        let last = t[CODEBOOK_LEN - 1];
        assert_eq!(last.offset, [0.0; 3]);
        assert!((last.radius - 1.0).abs() < 1e-6);
    }

    #[test]
    fn decode_scales_and_rejects_out_of_table() {
        let last = (CODEBOOK_LEN - 1) as u16;
        let (c, r) = decode(last, [1.0, 2.0, 3.0], 2.0).unwrap();
        assert_eq!(c, [1.0, 2.0, 3.0]);
        assert!((r - 2.0).abs() < 1e-6);
        assert!(decode(CODEBOOK_LEN as u16, [0.0; 3], 1.0).is_none());
        assert!(decode(8191, [0.0; 3], 1.0).is_none());
    }
}
