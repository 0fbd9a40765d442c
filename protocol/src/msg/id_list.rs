//! How a Resume names its cut on the wire: the ids sorted, as LEB128 gaps from the previous one
//! in one byte string (a cut of neighbouring nodes costs about a byte an id, where bincode's
//! varints cost three to five). The server does not depend on the order of the names; a repeated
//! id travels as a zero gap, so the server still answers it with its own error.

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::node_id::NodeId;
use crate::varint::{VarintError, put_varint, read_varint};

pub fn serialize<S: Serializer>(ids: &[NodeId], serializer: S) -> Result<S::Ok, S::Error> {
    let mut sorted: Vec<u64> = ids.iter().map(|id| id.0).collect();
    sorted.sort_unstable();
    let mut bytes = Vec::with_capacity(sorted.len() * 2);
    let mut prev = 0u64;
    for id in sorted {
        put_varint(&mut bytes, id - prev);
        prev = id;
    }
    bytes.serialize(serializer)
}

pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<NodeId>, D::Error> {
    let bytes = Vec::<u8>::deserialize(deserializer)?;
    let mut ids = Vec::new();
    let (mut prev, mut pos) = (0u64, 0usize);
    while pos < bytes.len() {
        let gap = read_varint(&bytes, &mut pos).map_err(|e| match e {
            VarintError::Truncated => D::Error::custom("the node id list ends inside a gap"),
            VarintError::Overflow => D::Error::custom("a node id gap is longer than 64 bits"),
        })?;
        prev = prev
            .checked_add(gap)
            .ok_or_else(|| D::Error::custom("node ids overflow 64 bits"))?;
        ids.push(NodeId(prev));
    }
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use crate::msg::{ClientMsg, decode_client, encode_client};
    use crate::node_id::NodeId;

    /// The hollow list repeats the cut, so the last bytes of the message are an id list.
    fn resume(cut: Vec<NodeId>) -> ClientMsg {
        ClientMsg::Resume {
            model: "m".into(),
            hollow: cut.clone(),
            cut,
        }
    }

    #[test]
    fn cuts_travel_sorted_and_small() {
        let cut: Vec<NodeId> = (0..2000u64).rev().map(|i| NodeId(4096 + 2 * i)).collect();
        let bytes = encode_client(&resume(cut.clone())).expect("encode");
        assert!(bytes.len() < 2 * cut.len() + 16, "{} bytes", bytes.len());
        let mut sorted = cut;
        sorted.sort();
        assert_eq!(decode_client(&bytes).expect("decode"), resume(sorted));
        // Repeats survive as repeats (the server refuses them by name); extremes round trip.
        let odd = vec![NodeId(1), NodeId(7), NodeId(7), NodeId(u64::MAX)];
        let back = decode_client(&encode_client(&resume(odd.clone())).expect("encode"));
        assert_eq!(back.expect("decode"), resume(odd));
    }

    #[test]
    fn bad_gaps_are_errors() {
        let mut bytes = encode_client(&resume(vec![NodeId(5)])).expect("encode");
        // Make the last gap byte a continuation: the list now ends inside a gap.
        if let Some(last) = bytes.last_mut() {
            *last |= 0x80;
        }
        assert!(decode_client(&bytes).is_err());
        let overflow = encode_client(&resume(vec![NodeId(u64::MAX)])).expect("encode");
        let mut twice = overflow.clone();
        // A second maximal gap after u64::MAX overflows.
        let gap: Vec<u8> = overflow[overflow.len() - 10..].to_vec();
        let len_at = overflow.len() - 11;
        twice[len_at] += 10;
        twice.extend_from_slice(&gap);
        assert!(decode_client(&twice).is_err());
    }
}
