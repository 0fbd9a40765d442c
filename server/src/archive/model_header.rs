//! The model-header section: counts a reader cross-checks against the other sections, and the
//! [`ModelCodec`] (quantization box, offset, codebooks, colour flag) every client needs before
//! it can decode a node. A fixed little-endian layout (documented in the module above) rather
//! than a serde encoding, so the bytes are specified without reference to a crate's version.

use cas_protocol::codebook::{MAX_SIGMA_C_CLASSES, MAX_SIGMA_N_CLASSES, MAX_SIGMA_P_CLASSES};
use cas_protocol::quant::ModelKind;
use cas_protocol::{Codebooks, ModelCodec, QuantParams};

use super::layout::ByteReader;

/// Fixed part of the section before the codebook arrays.
const FIXED_BYTES: usize = 8 + 4 * 5 + 4 * 2 + 8 * 3 + 4 * 6 + 4 * 3;

/// Contents of the model-header section.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelHeader {
    /// Points of the input the tree was built from (= the root's point count).
    pub input_points: u64,
    pub node_count: u32,
    pub leaf_count: u32,
    /// Depth of the deepest node; the root is depth 0.
    pub max_depth: u32,
    /// Bytes per node record (13, or 17 with colour, for statistical models).
    pub record_len: u32,
    /// Leaf size the builder used; informational, 0 when unknown.
    pub leaf_size: u32,
    pub codec: ModelCodec,
}

fn kind_code(kind: ModelKind) -> u32 {
    match kind {
        ModelKind::Statistical => 0,
        ModelKind::Differential => 1,
    }
}

/// Largest model-local coordinate an archive may hold: far beyond any real scan in metres,
/// far below where f32 camera arithmetic overflows.
const MAX_LOCAL_COORD: f32 = 1e9;
/// Largest world offset (f64).
const MAX_OFFSET: f64 = 1e15;
/// Largest σ per codebook: σ_p in model units, σ_n in radians, σ_c in RGB units of [0, 1].
const MAX_SIGMA_P: f32 = 2.0 * MAX_LOCAL_COORD;
const MAX_SIGMA_N_RAD: f32 = 10.0;
const MAX_SIGMA_C: f32 = 10.0;

/// Every σ of a codebook is finite, not negative and at most `max`.
fn check_book<'a>(
    name: &str,
    values: impl Iterator<Item = &'a f32>,
    max: f32,
) -> Result<(), String> {
    for &v in values {
        if !(v >= 0.0 && v <= max) {
            return Err(format!("{name} codebook holds {v}, outside [0, {max:e}]"));
        }
    }
    Ok(())
}

impl ModelHeader {
    pub fn to_bytes(&self) -> Vec<u8> {
        let books = &self.codec.codebooks;
        let mut out = Vec::with_capacity(
            FIXED_BYTES
                + books.sigma_p.len() * 12
                + books.sigma_n.len() * 8
                + books.sigma_c.len() * 12,
        );
        out.extend_from_slice(&self.input_points.to_le_bytes());
        for v in [
            self.node_count,
            self.leaf_count,
            self.max_depth,
            self.record_len,
            self.leaf_size,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&kind_code(self.codec.kind).to_le_bytes());
        out.extend_from_slice(&u32::from(self.codec.has_color).to_le_bytes());
        let quant = &self.codec.quant;
        for v in quant.offset {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in quant.bbox_min.iter().chain(&quant.bbox_max) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for len in [
            books.sigma_p.len(),
            books.sigma_n.len(),
            books.sigma_c.len(),
        ] {
            // Lengths are bounded by the 12/12/6-bit class fields; the writer checks that.
            out.extend_from_slice(&(len as u32).to_le_bytes());
        }
        let floats = books
            .sigma_p
            .iter()
            .flatten()
            .chain(books.sigma_n.iter().flatten());
        for v in floats.chain(books.sigma_c.iter().flatten()) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// Parses the section and checks every value a server would send (a client computes its
    /// camera from the box and its bounds from the σ); the error is a message for
    /// [`super::ArchiveError::Malformed`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        let mut r = ByteReader::new(bytes);
        let short =
            |r: &ByteReader| format!("ends early at byte {} of {}", r.position(), bytes.len());
        let mut u32s = [0u32; 7];
        let input_points = r.u64().ok_or_else(|| short(&r))?;
        for v in &mut u32s {
            *v = r.u32().ok_or_else(|| short(&r))?;
        }
        let [
            node_count,
            leaf_count,
            max_depth,
            record_len,
            leaf_size,
            kind,
            has_color,
        ] = u32s;
        let kind = match kind {
            0 => ModelKind::Statistical,
            1 => ModelKind::Differential,
            other => return Err(format!("unknown codec kind {other}")),
        };
        let has_color = match has_color {
            0 => false,
            1 => true,
            other => return Err(format!("colour flag is {other}, expected 0 or 1")),
        };
        let mut offset = [0f64; 3];
        for v in &mut offset {
            *v = r.f64().ok_or_else(|| short(&r))?;
        }
        let mut bbox = [0f32; 6];
        for v in &mut bbox {
            *v = r.f32().ok_or_else(|| short(&r))?;
        }
        if offset.iter().any(|v| !v.is_finite()) || bbox.iter().any(|v| !v.is_finite()) {
            return Err("offset or bounding box is not finite".into());
        }
        if offset.iter().any(|v| v.abs() > MAX_OFFSET) {
            return Err(format!("offset {offset:?} is beyond ±{MAX_OFFSET:e}"));
        }
        if bbox.iter().any(|v| v.abs() > MAX_LOCAL_COORD) {
            return Err(format!(
                "bounding box {bbox:?} is beyond ±{MAX_LOCAL_COORD:e} model units"
            ));
        }
        if (0..3).any(|k| bbox[k] > bbox[k + 3]) {
            return Err(format!(
                "bounding box minimum exceeds its maximum: {bbox:?}"
            ));
        }
        let mut lens = [0usize; 3];
        for v in &mut lens {
            *v = r.u32().ok_or_else(|| short(&r))? as usize;
        }
        let limits = [
            MAX_SIGMA_P_CLASSES,
            MAX_SIGMA_N_CLASSES,
            MAX_SIGMA_C_CLASSES,
        ];
        for ((len, limit), name) in lens.iter().zip(limits).zip(["σ_p", "σ_n", "σ_c"]) {
            if *len > limit {
                return Err(format!(
                    "{name} codebook has {len} entries, at most {limit} allowed"
                ));
            }
        }
        let floats_needed = (lens[0] * 3 + lens[1] * 2 + lens[2] * 3) * 4;
        if r.remaining() != floats_needed {
            return Err(format!(
                "codebooks need {floats_needed} bytes after byte {}, section has {}",
                r.position(),
                r.remaining()
            ));
        }
        let mut next = || r.f32().unwrap_or(0.0);
        let sigma_p: Vec<[f32; 3]> = (0..lens[0]).map(|_| [next(), next(), next()]).collect();
        let sigma_n: Vec<[f32; 2]> = (0..lens[1]).map(|_| [next(), next()]).collect();
        let sigma_c: Vec<[f32; 3]> = (0..lens[2]).map(|_| [next(), next(), next()]).collect();
        check_book("σ_p", sigma_p.iter().flatten(), MAX_SIGMA_P)?;
        check_book("σ_n", sigma_n.iter().flatten(), MAX_SIGMA_N_RAD)?;
        check_book("σ_c", sigma_c.iter().flatten(), MAX_SIGMA_C)?;
        Ok(Self {
            input_points,
            node_count,
            leaf_count,
            max_depth,
            record_len,
            leaf_size,
            codec: ModelCodec {
                dp: None,
                kind,
                quant: QuantParams {
                    offset,
                    bbox_min: [bbox[0], bbox[1], bbox[2]],
                    bbox_max: [bbox[3], bbox[4], bbox[5]],
                },
                codebooks: Codebooks {
                    sigma_p,
                    sigma_n,
                    sigma_c,
                },
                has_color,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use cas_protocol::codebook::Codebooks;
    use cas_protocol::quant::{ModelCodec, ModelKind, QuantParams};

    use super::ModelHeader;

    fn header() -> ModelHeader {
        ModelHeader {
            input_points: 10,
            node_count: 3,
            leaf_count: 2,
            max_depth: 1,
            record_len: 13,
            leaf_size: 16,
            codec: ModelCodec {
                dp: None,
                kind: ModelKind::Statistical,
                quant: QuantParams {
                    offset: [1.0, 2.0, 3.0],
                    bbox_min: [-1.0; 3],
                    bbox_max: [1.0; 3],
                },
                codebooks: Codebooks {
                    sigma_p: vec![[0.5, 0.2, 0.0]],
                    sigma_n: vec![[0.1, 0.05]],
                    sigma_c: vec![],
                },
                has_color: false,
            },
        }
    }

    /// Values a server would hand to clients are checked where the archive is read: a box
    /// whose size overflows a camera, an inverted box, a NaN or negative σ.
    #[test]
    fn implausible_values_are_refused() {
        assert_eq!(ModelHeader::from_bytes(&header().to_bytes()), Ok(header()));
        type Spoil = Box<dyn Fn(&mut ModelHeader)>;
        let cases: Vec<(Spoil, &str)> = vec![
            (Box::new(|h| h.codec.quant.bbox_max = [3e38; 3]), "beyond"),
            (
                Box::new(|h| h.codec.quant.bbox_min = [2.0; 3]),
                "exceeds its maximum",
            ),
            (Box::new(|h| h.codec.quant.offset[1] = 1e300), "offset"),
            (
                Box::new(|h| h.codec.codebooks.sigma_p[0][1] = f32::NAN),
                "σ_p codebook",
            ),
            (
                Box::new(|h| h.codec.codebooks.sigma_n[0][0] = -0.1),
                "σ_n codebook",
            ),
            (
                Box::new(|h| h.codec.codebooks.sigma_p[0][0] = f32::INFINITY),
                "σ_p codebook",
            ),
        ];
        for (spoil, needle) in cases {
            let mut h = header();
            spoil(&mut h);
            let err = ModelHeader::from_bytes(&h.to_bytes()).expect_err(needle);
            assert!(err.contains(needle), "{err}");
        }
    }
}
