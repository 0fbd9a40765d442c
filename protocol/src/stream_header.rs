//! The stream header both ends send first on every connection, before any bincode: a fixed
//! magic, then the protocol version as a u32 little-endian (the shape of Rerun's
//! `StreamHeader`). bincode encodes by position, so two builds whose wire types differ must
//! never get as far as decoding each other's messages: the header lets each end name both
//! versions and stop. On TCP the 8 bytes are the first bytes of the stream, unframed; on
//! WebSocket they are the first binary message.

use thiserror::Error;

use crate::msg::PROTOCOL_VERSION;

/// "Context-Aware Samples, Stream".
pub const MAGIC: [u8; 4] = *b"CASS";

/// Bytes of the header: the magic and the version.
pub const HEADER_BYTES: usize = 8;

/// This build's header.
pub fn header() -> [u8; HEADER_BYTES] {
    header_for(PROTOCOL_VERSION)
}

/// The header of protocol `version` (tests speak other versions with it).
pub fn header_for(version: u32) -> [u8; HEADER_BYTES] {
    let mut out = [0; HEADER_BYTES];
    out[..4].copy_from_slice(&MAGIC);
    out[4..].copy_from_slice(&version.to_le_bytes());
    out
}

/// Why a peer's first bytes are not a header this build can go on from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
pub enum HeaderError {
    /// Not this protocol at all (another service, a client older than the header, a scan).
    #[error(
        "the peer does not speak this protocol (its first bytes are {found:02x?}, not the magic \"CASS\")"
    )]
    NotThisProtocol { found: [u8; 4] },
    #[error("the peer speaks protocol version {theirs}; this build speaks version {ours}")]
    VersionMismatch { ours: u32, theirs: u32 },
    #[error("the peer's header is {len} bytes, not {HEADER_BYTES}")]
    WrongLength { len: usize },
}

/// Checks a peer's header against this build's version; returns the peer's version.
pub fn check(bytes: &[u8]) -> Result<u32, HeaderError> {
    let header: &[u8; HEADER_BYTES] = bytes.try_into().map_err(|_| wrong_length_or_magic(bytes))?;
    let (magic, version) = header.split_at(4);
    if magic != MAGIC {
        let mut found = [0; 4];
        found.copy_from_slice(magic);
        return Err(HeaderError::NotThisProtocol { found });
    }
    let mut v = [0; 4];
    v.copy_from_slice(version);
    let theirs = u32::from_le_bytes(v);
    if theirs != PROTOCOL_VERSION {
        return Err(HeaderError::VersionMismatch {
            ours: PROTOCOL_VERSION,
            theirs,
        });
    }
    Ok(theirs)
}

/// A wrong-sized header that does not even start with the magic is another protocol.
fn wrong_length_or_magic(bytes: &[u8]) -> HeaderError {
    match bytes.first_chunk::<4>() {
        Some(magic) if *magic != MAGIC => HeaderError::NotThisProtocol { found: *magic },
        _ => HeaderError::WrongLength { len: bytes.len() },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_build_accepts_its_own_header() {
        assert_eq!(check(&header()), Ok(PROTOCOL_VERSION));
    }

    #[test]
    fn another_version_is_named_with_ours() {
        let err = check(&header_for(PROTOCOL_VERSION + 1)).unwrap_err();
        assert_eq!(
            err,
            HeaderError::VersionMismatch {
                ours: PROTOCOL_VERSION,
                theirs: PROTOCOL_VERSION + 1
            }
        );
        let text = err.to_string();
        assert!(
            text.contains(&format!("version {}", PROTOCOL_VERSION + 1)),
            "{text}"
        );
        assert!(
            text.contains(&format!("version {PROTOCOL_VERSION}")),
            "{text}"
        );
    }

    #[test]
    fn other_protocols_and_short_headers_are_refused() {
        assert!(matches!(
            check(b"GET / HT"),
            Err(HeaderError::NotThisProtocol { found }) if &found == b"GET "
        ));
        // A framed bincode message of the protocol before the header: length prefix first.
        assert!(matches!(
            check(&[9, 0, 0, 0, 0, 3, 5, 0x67]),
            Err(HeaderError::NotThisProtocol { .. })
        ));
        assert_eq!(check(b"CASS"), Err(HeaderError::WrongLength { len: 4 }));
        assert_eq!(check(b""), Err(HeaderError::WrongLength { len: 0 }));
        assert!(matches!(
            check(b"xy"),
            Err(HeaderError::WrongLength { len: 2 })
        ));
    }
}
