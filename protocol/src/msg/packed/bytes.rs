//! A bounds-checked reader over one packed body whose every failure is a [`PackError`].

use super::PackError;
use crate::varint::{VarintError, read_varint};

pub(super) use crate::varint::put_varint;

/// A cursor over one packed body.
pub(super) struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Reader { bytes, pos: 0 }
    }

    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    pub fn byte(&mut self) -> Result<u8, PackError> {
        let b = *self.bytes.get(self.pos).ok_or(PackError::Truncated)?;
        self.pos += 1;
        Ok(b)
    }

    pub fn take(&mut self, len: usize) -> Result<&'a [u8], PackError> {
        let end = self.pos.checked_add(len).ok_or(PackError::Truncated)?;
        let slice = self.bytes.get(self.pos..end).ok_or(PackError::Truncated)?;
        self.pos = end;
        Ok(slice)
    }

    pub fn u64_le(&mut self) -> Result<u64, PackError> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }

    pub fn varint(&mut self) -> Result<u64, PackError> {
        read_varint(self.bytes, &mut self.pos).map_err(|e| match e {
            VarintError::Truncated => PackError::Truncated,
            VarintError::Overflow => PackError::VarintOverflow,
        })
    }

    /// A varint that counts items each taking at least `min_bytes` of what is left (or, with
    /// `min_bytes == 0`, at most `limit`): a hostile count cannot make the caller allocate.
    pub fn count(&mut self, min_bytes: usize, limit: usize) -> Result<usize, PackError> {
        let n = self.varint()?;
        let n = usize::try_from(n).map_err(|_| PackError::CountTooLarge)?;
        let cap = self
            .remaining()
            .checked_div(min_bytes)
            .map_or(limit, |most| limit.min(most));
        if n > cap {
            return Err(PackError::CountTooLarge);
        }
        Ok(n)
    }

    pub fn finish(&self) -> Result<(), PackError> {
        match self.remaining() {
            0 => Ok(()),
            extra => Err(PackError::TrailingBytes { extra }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varint_failures_are_pack_errors() {
        assert_eq!(
            Reader::new(&[0xff; 11]).varint(),
            Err(PackError::VarintOverflow)
        );
        assert_eq!(Reader::new(&[0x80]).varint(), Err(PackError::Truncated));
    }
}
