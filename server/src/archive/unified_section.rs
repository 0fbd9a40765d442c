//! Section 9, the correlations of an archive's unified nodes (`cas-server build --pca`): u32
//! count, u32 block length, the nodes' indices (u32, strictly ascending), then one block of
//! `cas_protocol::sp::unified_code` per node in the same order. Nodes not listed are separate.
//! Optional: archives without it are all separate, and readers that predate it skip it.

use cas_protocol::generate::unified::UnifiedCoeffs;
use cas_protocol::sp::unified_code::{block_len, decode_block, encode_block};

use super::layout::ByteReader;

/// The unified nodes of an archive, decoded.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UnifiedNodes {
    /// Node indices, ascending.
    nodes: Vec<u32>,
    coeffs: Vec<UnifiedCoeffs>,
}

impl UnifiedNodes {
    /// From (node index, correlations) pairs in any order; a node named twice keeps its last.
    pub fn new(mut pairs: Vec<(u32, UnifiedCoeffs)>) -> Self {
        pairs.sort_by_key(|p| p.0);
        pairs.dedup_by_key(|p| p.0);
        let (nodes, coeffs) = pairs.into_iter().unzip();
        Self { nodes, coeffs }
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The correlations of node `index`, `None` for a separate node.
    pub fn get(&self, index: u32) -> Option<&UnifiedCoeffs> {
        self.nodes
            .binary_search(&index)
            .ok()
            .map(|i| &self.coeffs[i])
    }

    pub fn iter(&self) -> impl Iterator<Item = (u32, &UnifiedCoeffs)> {
        self.nodes.iter().copied().zip(&self.coeffs)
    }

    /// The section bytes; `color` as in the archive's codec.
    pub fn to_bytes(&self, color: bool) -> Vec<u8> {
        let len = block_len(color);
        let mut out = Vec::with_capacity(8 + self.len() * (4 + len));
        out.extend_from_slice(&(self.len() as u32).to_le_bytes());
        out.extend_from_slice(&(len as u32).to_le_bytes());
        for n in &self.nodes {
            out.extend_from_slice(&n.to_le_bytes());
        }
        for c in &self.coeffs {
            encode_block(c, color, &mut out);
        }
        out
    }

    /// Parses and checks the section of an archive of `node_count` nodes.
    pub fn from_bytes(bytes: &[u8], color: bool, node_count: u32) -> Result<Self, String> {
        let mut r = ByteReader::new(bytes);
        let (Some(count), Some(len)) = (r.u32(), r.u32()) else {
            return Err(format!("{} bytes, too short for its counts", bytes.len()));
        };
        if len as usize != block_len(color) {
            return Err(format!(
                "blocks of {len} bytes, expected {} for an archive {} colour",
                block_len(color),
                if color { "with" } else { "without" }
            ));
        }
        let expected = 8 + u64::from(count) * (4 + u64::from(len));
        if bytes.len() as u64 != expected {
            return Err(format!(
                "{} bytes for {count} nodes, expected {expected}",
                bytes.len()
            ));
        }
        let mut nodes = Vec::with_capacity(count as usize);
        for _ in 0..count {
            let n = r.u32().ok_or("ends inside the node list")?;
            if n >= node_count || nodes.last().is_some_and(|&last| n <= last) {
                return Err(format!(
                    "node {n} out of order or outside the {node_count} nodes"
                ));
            }
            nodes.push(n);
        }
        let blocks = &bytes[8 + 4 * count as usize..];
        let coeffs = blocks
            .chunks_exact(len as usize)
            .zip(&nodes)
            .map(|(b, n)| decode_block(b, color).map_err(|e| format!("node {n}: {e}")))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { nodes, coeffs })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn coeffs(v: f32) -> UnifiedCoeffs {
        UnifiedCoeffs {
            normal: [[v, 0.0, 0.0], [0.0, -v, 0.0]],
            color: [[0.0, v, 0.0], [0.0; 3], [0.0; 3]],
        }
    }

    #[test]
    fn sections_round_trip_and_bad_ones_are_refused() {
        let u = UnifiedNodes::new(vec![(7, coeffs(0.6)), (2, coeffs(-0.2)), (7, coeffs(0.6))]);
        assert_eq!(u.len(), 2);
        for color in [false, true] {
            let bytes = u.to_bytes(color);
            let back = UnifiedNodes::from_bytes(&bytes, color, 8).unwrap();
            assert_eq!(back.nodes, vec![2, 7]);
            let k = back.get(7).unwrap();
            assert!((k.normal[0][0] - 0.6).abs() < 0.034, "{k:?}");
            assert!(back.get(3).is_none());
            // Node 7 is outside a 5-node tree; the other colour's block length is wrong.
            assert!(UnifiedNodes::from_bytes(&bytes, color, 5).is_err());
            assert!(UnifiedNodes::from_bytes(&bytes, !color, 8).is_err());
            assert!(UnifiedNodes::from_bytes(&bytes[..bytes.len() - 1], color, 8).is_err());
        }
        let mut unsorted = u.to_bytes(false);
        unsorted[8..16].copy_from_slice(&[7, 0, 0, 0, 2, 0, 0, 0]);
        let err = UnifiedNodes::from_bytes(&unsorted, false, 8).unwrap_err();
        assert!(err.contains("out of order"), "{err}");
    }
}
