//! The cut digest carried in every Update: an order-independent checksum of the node ids in the
//! cut, so a client can verify its own cut against the server's mirror after each update
//! without the server sending the cut itself.

use crate::node_id::NodeId;

/// SplitMix64 finaliser (Steele et al.): a cheap bijective mixer, so distinct ids give
/// well-spread terms and a wrapping sum of them rarely collides.
pub fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Contribution of one cut node to the digest; the digest is the wrapping sum of these, so a
/// split or merge updates it incrementally (subtract the leaving terms, add the entering ones).
pub fn cut_digest_term(id: NodeId) -> u64 {
    splitmix64(id.0)
}

/// Digest of a whole cut (any order).
pub fn cut_digest(cut: impl IntoIterator<Item = NodeId>) -> u64 {
    cut.into_iter()
        .fold(0u64, |acc, id| acc.wrapping_add(cut_digest_term(id)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn digest_is_order_independent_and_incremental() {
        let a = cut_digest([NodeId(2), NodeId(6), NodeId(7)]);
        let b = cut_digest([NodeId(7), NodeId(2), NodeId(6)]);
        assert_eq!(a, b);
        // Splitting node 3 into 6 and 7 changes the digest by exactly those terms.
        let before = cut_digest([NodeId(2), NodeId(3)]);
        let after = before
            .wrapping_sub(cut_digest_term(NodeId(3)))
            .wrapping_add(cut_digest_term(NodeId(6)))
            .wrapping_add(cut_digest_term(NodeId(7)));
        assert_eq!(after, a);
        assert_ne!(before, a);
    }
}
