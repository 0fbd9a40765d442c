//! Byte-level helpers of the packed formats: LEB128 varints and a bounds-checked reader whose every failure is a [`PackError`].

use super::PackError;

pub(super) fn put_varint(out: &mut Vec<u8>, mut value: u64) {
    while value >= 0x80 {
        out.push((value as u8) | 0x80);
        value >>= 7;
    }
    out.push(value as u8);
}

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
        let mut value = 0u64;
        for shift in (0..64).step_by(7) {
            let b = self.byte()?;
            let part = u64::from(b & 0x7f);
            if shift == 63 && part > 1 {
                return Err(PackError::VarintOverflow);
            }
            value |= part << shift;
            if b & 0x80 == 0 {
                return Ok(value);
            }
        }
        Err(PackError::VarintOverflow)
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
    fn varints_round_trip_and_refuse_overflow() {
        let values = [0u64, 1, 127, 128, 300, 1 << 35, u64::MAX];
        let mut out = Vec::new();
        for v in values {
            put_varint(&mut out, v);
        }
        let mut r = Reader::new(&out);
        for v in values {
            assert_eq!(r.varint().expect("varint"), v);
        }
        assert!(r.finish().is_ok());
        let eleven = [0xffu8; 11];
        assert_eq!(
            Reader::new(&eleven).varint(),
            Err(PackError::VarintOverflow)
        );
        assert_eq!(Reader::new(&[0x80]).varint(), Err(PackError::Truncated));
    }
}
