//! Framing of message payloads on byte streams (TCP): a u32 little-endian payload length, then
//! the payload. `check` tells a buffer that holds a whole frame from one that needs more bytes
//! (`Incomplete`) and from one that can never become a valid frame (`Invalid`), without
//! allocating, so a reader can reject a hostile length prefix before buffering it.
//! WebSocket carries the same payload bytes, one binary message per frame, with no prefix.

use thiserror::Error;

/// Bytes of the length prefix.
pub const PREFIX_BYTES: usize = 4;

/// Largest payload a frame may carry (the decoder's allocation limit too).
pub const MAX_FRAME_BYTES: usize = 16 << 20;

/// Why a buffer does not start with a usable frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
pub enum FrameError {
    /// More bytes are needed; not an error of the peer (yet).
    #[error("incomplete frame")]
    Incomplete,
    #[error("invalid frame: {0}")]
    Invalid(InvalidFrame),
}

/// A frame that can never become valid, however many bytes follow.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
pub enum InvalidFrame {
    #[error("zero-length payload")]
    Empty,
    #[error("payload of {len} bytes exceeds the limit of {max}")]
    TooLarge { len: u64, max: usize },
}

/// [`check_with_limit`] with [`MAX_FRAME_BYTES`].
pub fn check(buf: &[u8]) -> Result<usize, FrameError> {
    check_with_limit(buf, MAX_FRAME_BYTES)
}

/// Length of the frame at the start of `buf`, prefix included, if it is all there.
/// The prefix alone decides `Invalid`, so an oversize frame is refused after 4 bytes.
pub fn check_with_limit(buf: &[u8], max_payload: usize) -> Result<usize, FrameError> {
    let Some(prefix) = buf.first_chunk::<PREFIX_BYTES>() else {
        return Err(FrameError::Incomplete);
    };
    let len = u32::from_le_bytes(*prefix);
    if len == 0 {
        return Err(FrameError::Invalid(InvalidFrame::Empty));
    }
    let len_usize = usize::try_from(len).map_err(|_| too_large(len, max_payload))?;
    if len_usize > max_payload {
        return Err(too_large(len, max_payload));
    }
    let total = PREFIX_BYTES + len_usize;
    if buf.len() < total {
        Err(FrameError::Incomplete)
    } else {
        Ok(total)
    }
}

fn too_large(len: u32, max: usize) -> FrameError {
    FrameError::Invalid(InvalidFrame::TooLarge {
        len: u64::from(len),
        max,
    })
}

/// [`parse_with_limit`] with [`MAX_FRAME_BYTES`].
pub fn parse(buf: &[u8]) -> Result<(&[u8], usize), FrameError> {
    parse_with_limit(buf, MAX_FRAME_BYTES)
}

/// The payload of the frame at the start of `buf` and the bytes it consumed.
pub fn parse_with_limit(buf: &[u8], max_payload: usize) -> Result<(&[u8], usize), FrameError> {
    let total = check_with_limit(buf, max_payload)?;
    Ok((&buf[PREFIX_BYTES..total], total))
}

/// Appends one frame (prefix + payload) to `out`.
pub fn write_frame(payload: &[u8], out: &mut Vec<u8>) -> Result<(), FrameError> {
    if payload.is_empty() {
        return Err(FrameError::Invalid(InvalidFrame::Empty));
    }
    if payload.len() > MAX_FRAME_BYTES {
        return Err(FrameError::Invalid(InvalidFrame::TooLarge {
            len: payload.len() as u64,
            max: MAX_FRAME_BYTES,
        }));
    }
    let len = u32::try_from(payload.len()).map_err(|_| too_large(u32::MAX, MAX_FRAME_BYTES))?;
    out.reserve(PREFIX_BYTES + payload.len());
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(payload);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn framed(payload: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        write_frame(payload, &mut out).expect("frame");
        out
    }

    #[test]
    fn whole_frame_parses_and_leaves_the_rest() {
        let mut buf = framed(b"hello");
        buf.extend_from_slice(&framed(b"xy"));
        assert_eq!(check(&buf), Ok(9));
        let (payload, used) = parse(&buf).expect("first");
        assert_eq!((payload, used), (&b"hello"[..], 9));
        let (payload, used) = parse(&buf[used..]).expect("second");
        assert_eq!((payload, used), (&b"xy"[..], 6));
    }

    #[test]
    fn truncated_frame_is_incomplete() {
        let buf = framed(b"hello");
        for cut in 0..buf.len() {
            assert_eq!(check(&buf[..cut]), Err(FrameError::Incomplete), "cut {cut}");
        }
    }

    #[test]
    fn oversize_and_zero_length_are_invalid_from_the_prefix_alone() {
        let over = ((MAX_FRAME_BYTES + 1) as u32).to_le_bytes();
        assert!(matches!(
            check(&over),
            Err(FrameError::Invalid(InvalidFrame::TooLarge { .. }))
        ));
        assert!(matches!(
            check(&u32::MAX.to_le_bytes()),
            Err(FrameError::Invalid(InvalidFrame::TooLarge { .. }))
        ));
        assert_eq!(
            check(&[0, 0, 0, 0]),
            Err(FrameError::Invalid(InvalidFrame::Empty))
        );
        // A smaller configured limit applies too.
        let buf = framed(&[7; 100]);
        assert!(matches!(
            check_with_limit(&buf, 99),
            Err(FrameError::Invalid(InvalidFrame::TooLarge {
                len: 100,
                max: 99
            }))
        ));
        assert_eq!(check_with_limit(&buf, 100), Ok(104));
    }

    #[test]
    fn writer_refuses_what_reader_would() {
        assert!(write_frame(&[], &mut Vec::new()).is_err());
    }
}
